"""`DOVE`: Algorithm 1 of the paper, on any gymnasium env with Box observation and action spaces.

    for episode in 1..K:
        run the deterministic policy for N steps, add the transitions to memory D      (online)
        train the M particles on D                                        eq. (1)      ensemble.py
        for b in 1..B:
            (b = 1: V's output scaled to the UCB targets' mean and std, V unchanged; ours)  value.py
            s0 <- states of D, perturbed locally, projected or clipped                 memory.py
            policy step: ascend J = mean(mu + beta sigma) by BPTT       eqs. (2)-(5)   rollout.py
                         (minus our squash penalty P on the pre-tanh output)           networks.py
            value step: roll out again under the new policy, fit V to ucb   eq. (6)    value.py
                        (Config.value_steps times, ours; once by default)
            stop (DivergenceError) if J, a target, a loss or a gradient is not finite, or J is beyond
            Config.divergence_factor's bound (ours)

The policy is deterministic and never noisy: exploration comes from optimism (beta > 0) alone.
All randomness comes from streams spawned from np.random.SeedSequence(config.seed).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import gymnasium
import numpy as np

from dove_ref.adam import AdamState, adam_init
from dove_ref.checks import (
    action_box,
    as_f64,
    box_space,
    check_bounded,
    check_int,
    check_loss,
    check_same_box,
    env_observation,
    env_step_values,
    observation_bounds,
    observation_scale,
)
from dove_ref.config import Config
from dove_ref.ensemble import fit_model
from dove_ref.iteration import policy_value_step
from dove_ref.memory import Memory, initial_states
from dove_ref.mlp import Params, forward, predict, trainable_keys
from dove_ref.networks import init_model, init_policy, init_value
from dove_ref.rollout import StateBox, ucb_returns
from dove_ref.value import explained_variance, polyak_average, rescale_value_output, value_loop_gain

FIXED_AT_INIT = ("seed", "M", "model_hidden", "model_activation", "policy_hidden", "policy_activation",
                 "policy_init_scale", "value_hidden", "value_activation", "value_init_scale")
"""The Config fields that `DOVE.__init__` builds the networks and RNG streams from, and that a replaced
Config must keep (any other field is read where it is used)."""

Progress = Callable[[str, int, int], None]
"""on_progress(phase, done, total), called inside an episode ('collect', 'model', 'policy')."""

RECORD_KEYS = ("episode", "return", "steps", "goal_steps", "model_loss", "J", "sigma", "value_loss",
               "explained_variance", "s0_at_bounds", "value_loop_gain", "seconds")
"""The keys of every record of `DOVE.train` (see its docstring), besides mean_<key> for its info_keys."""


def record_keys(info_keys: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Every key of a `DOVE.train` record with these info_keys."""
    return RECORD_KEYS + tuple(f"mean_{key}" for key in info_keys)


class DOVE:
    """The agent: networks, optimiser states, memory and RNG streams, trained by `train`."""

    def __init__(self, observation_space: object, action_space: object, config: Config | None = None,
                 project_states: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """`project_states` (optional) maps perturbed initial conditions s0 (B, n) onto the set of valid
        observations (e.g. the pendulum's unit circle, `dove_envs.sparse_pendulum.project_observation`);
        without it they are clipped to the observation Box where it is bounded."""
        self.config = cfg = Config() if config is None else config
        if project_states is not None and not callable(project_states):
            raise ValueError(f"project_states: expected None or a function of s0, got {project_states!r}")
        self.observation_space = box_space(observation_space, "observation_space")
        self.action_space = box_space(action_space, "action_space")
        self.obs_scale = observation_scale(observation_space)
        centre, half_range = action_box(action_space)
        n, m = self.obs_scale.shape[0], centre.shape[0]
        init_rng, self.start_rng, self.reset_rng, *self.member_rngs = [
            np.random.default_rng(s) for s in np.random.SeedSequence(cfg.seed).spawn(3 + cfg.M)
        ]
        self.model = init_model(init_rng, n, m, cfg)
        self.policy = init_policy(init_rng, self.obs_scale, centre, half_range, cfg)
        self.value = init_value(init_rng, self.obs_scale, cfg)
        self.model_opt = adam_init(self.model, trainable_keys(self.model))
        self.policy_opt = adam_init(self.policy, trainable_keys(self.policy))
        self.value_opt = adam_init(self.value, trainable_keys(self.value))
        self.value_target: Params | None = None  # V' of Config.value_target_tau < 1, made by `improve`
        self.memory = Memory.empty(n, m)
        self.episode = 0
        self.action_half_range = half_range
        self.project_states = project_states
        self.obs_low, self.obs_high = observation_bounds(observation_space)

    @property
    def config(self) -> Config:
        """The Config. Another may replace it between episodes (a run continued with other settings), but
        not in the fields that built the networks and the RNG streams (FIXED_AT_INIT): ValueError."""
        return self._config

    @config.setter
    def config(self, cfg: Config) -> None:
        if not isinstance(cfg, Config):
            raise ValueError(f"DOVE.config: expected a Config, got {type(cfg).__name__}")
        old = getattr(self, "_config", None)
        changed = [] if old is None else [f for f in FIXED_AT_INIT if getattr(cfg, f) != getattr(old, f)]
        if changed:
            raise ValueError(f"DOVE.config: {', '.join(changed)} built the agent's networks and RNG streams and "
                             f"cannot change: expected {[getattr(old, f) for f in changed]}, got "
                             f"{[getattr(cfg, f) for f in changed]} (start a new agent instead)")
        self._config = cfg

    # Read from the current Config whenever used, so that a replaced Config takes effect in all of them.
    @property
    def input_floor(self) -> np.ndarray:
        """The model's input normalisation floor in data units (Config.input_std_floor), (n + m,)."""
        return self.config.input_std_floor * np.concatenate([self.obs_scale, self.action_half_range])

    @property
    def target_floor(self) -> np.ndarray:
        """The model's target floor in data units (Config.target_std_floor, reward_std_floor), (n + 1,)."""
        return np.append(self.config.target_std_floor * self.obs_scale, self.config.reward_std_floor)

    @property
    def start_floor(self) -> np.ndarray:
        """The initial conditions' perturbation floor in data units (Config.perturb_floor), (n,)."""
        return self.config.perturb_floor * self.obs_scale

    @property
    def state_box(self) -> StateBox | None:
        """The box that rollouts clip predicted states to, or None (Config.clip_rollout_states)."""
        return (self.obs_low, self.obs_high) if self.config.clip_rollout_states else None

    def act(self, obs: object) -> np.ndarray:
        """The deterministic action pi(obs): obs (n,) -> (m,), or (B, n) -> (B, m), float64."""
        n = self.obs_scale.shape[0]
        x = as_f64(obs, "observation")
        if x.shape[-1:] != (n,) or x.ndim > 2:
            raise ValueError(f"observation: expected shape ({n},) or (B, {n}), got {x.shape}")
        return forward(self.policy, x)[0]

    # --- Algorithm 1, online phase --------------------------------------------------------------------
    def collect(self, env: gymnasium.Env, on_progress: Progress | None = None,
                info_keys: tuple[str, ...] = ()) -> dict[str, float]:
        """Run one episode with the current policy and add its transitions to memory.

        Returns return, steps, goal_steps (steps with info["in_goal"]) and the episode mean of every
        numeric info entry named in `info_keys` (as "mean_<key>"). An env's bad output (a NaN reward, an
        observation of another shape, a missing info entry) raises EnvDataError and adds nothing to memory.
        """
        limit = self.config.N or getattr(getattr(env, "spec", None), "max_episode_steps", None)
        if limit is None:
            raise ValueError("the env has no max_episode_steps; set Config.N to bound an episode")
        seed = int(self.reset_rng.integers(2**31))
        obs, _ = env.reset(seed=seed)
        n = self.obs_scale.shape[0]
        s = env_observation(obs, n, f"episode {self.episode + 1}, env.reset")
        states, actions, next_states, rewards = [], [], [], []
        goal_steps = 0
        info_sums = dict.fromkeys(info_keys, 0.0)
        for t in range(limit):
            a = np.asarray(self.act(s), dtype=self.action_space.dtype)  # what the env is given
            obs, r, terminated, truncated, info = env.step(a)
            s_next, r, in_goal, values = env_step_values(obs, r, info, n, info_keys,
                                                         f"episode {self.episode + 1}, step {t + 1}")
            states.append(s)
            actions.append(a)
            next_states.append(s_next)
            rewards.append(r)
            goal_steps += in_goal
            for key, value in zip(info_keys, values):
                info_sums[key] += value
            s = s_next
            if on_progress is not None and (t + 1) % 50 == 0:
                on_progress("collect", t + 1, limit)
            if terminated or truncated:
                break
        self.memory = self.memory.add(states, actions, next_states, rewards)
        means = {f"mean_{key}": total / len(rewards) for key, total in info_sums.items()}
        return {"return": float(np.sum(rewards)), "steps": len(rewards), "goal_steps": goal_steps, **means}

    # --- Algorithm 1, offline phase -------------------------------------------------------------------
    def train_model(self) -> float:
        """Eq. (1) on all of memory; returns the mean loss of the last tenth of the steps."""
        cfg = self.config
        self.model, self.model_opt, losses = fit_model(
            self.model, self.model_opt, self.memory, self.member_rngs,
            steps=cfg.model_steps, batch_size=cfg.model_batch_size, lr=cfg.model_lr,
            input_floor=self.input_floor, target_floor=self.target_floor,
            adam=cfg.adam_kwargs,
        )
        return float(losses[-max(1, len(losses) // 10):].mean())

    def initial_states(self) -> np.ndarray:
        """A batch s0 (batch_size, n) of initial conditions: states of D perturbed (memory.py), then mapped by
        `project_states` if given (the pendulum's leaves its velocity unbounded), else clipped to the Box where
        bounded: a perturbed state should be one the env can be in, or the models are never corrected there."""
        cfg = self.config
        s0 = initial_states(self.memory, self.start_rng, cfg.batch_size, cfg.perturb_scale, self.start_floor,
                            cap=cfg.perturb_cap * self.obs_scale,
                            unperturbed=round(cfg.unperturbed_fraction * cfg.batch_size))
        if self.project_states is None:
            return np.clip(s0, self.obs_low, self.obs_high)
        return as_f64(self.project_states(s0), "project_states(s0)", s0.shape)

    @property
    def rollout_kwargs(self) -> dict:
        """The keyword arguments of this agent's rollouts: Config.rollout_kwargs and its state box."""
        return {**self.config.rollout_kwargs, "state_box": self.state_box}

    def improve(self, on_progress: Progress | None = None) -> dict[str, float]:
        """B iterations of one policy step and Config.value_steps value steps, eq. (6)."""
        cfg = self.config
        if len(self.memory) == 0:
            raise ValueError("improve: memory is empty; collect an episode first")
        stats = np.empty((cfg.B, 3))
        reward_scale = max(float(np.abs(self.memory.r).max()), cfg.reward_std_floor)
        bound = cfg.divergence_factor * reward_scale / (1.0 - cfg.gamma)  # Config.divergence_factor
        # the slow copy V' of Config.value_target_tau (None: the targets use V), started from V
        slow = None if cfg.value_target_tau == 1.0 else self.value if self.value_target is None else self.value_target
        for b in range(cfg.B):
            s0 = self.initial_states()
            if b == 0:  # V's output scale follows its targets (see value.rescale_value_output)
                target = ucb_returns(self.policy, self.model, self.value, s0, **self.rollout_kwargs).ucb
                where = f"before episode {self.episode + 1}'s first policy step"
                mean = check_loss(float(target.mean()), "the mean UCB target (eq. 5)", where)
                std = check_loss(max(float(target.std()), cfg.value_std_floor), "the UCB targets' std", where)
                self.value = rescale_value_output(self.value, mean, std)
                if slow is not None:
                    slow = rescale_value_output(slow, mean, std)
            (self.policy, self.value, self.policy_opt, self.value_opt), stats[b] = policy_value_step(
                self.policy, self.value, self.model, self.policy_opt, self.value_opt, s0, cfg, self.state_box,
                value_target=slow,
            )
            if slow is not None:
                slow = polyak_average(slow, self.value, cfg.value_target_tau)
            check_bounded(stats[b, 0], bound, "policy objective J (eq. 6)",
                          f"in policy step {b + 1} of episode {self.episode + 1}",
                          f"divergence_factor {cfg.divergence_factor:g} x max(|r| in memory, reward_std_floor) "
                          f"{reward_scale:.4g} / (1 - gamma) (a smaller value_lr or beta may keep J bounded)")
            if on_progress is not None and (b + 1) % 10 == 0:
                on_progress("policy", b + 1, cfg.B)
        self.value_target = slow
        J, sigma, v_loss = stats.mean(axis=0)
        # V against fresh targets on the last batch (no new draw: the RNG streams are untouched)
        fresh = ucb_returns(self.policy, self.model, self.value, s0, **self.rollout_kwargs)
        v0 = predict(self.value, s0)[:, 0]
        ev = explained_variance(v0, fresh.ucb, cfg.value_std_floor)
        gain = value_loop_gain(v0, fresh.v_T, cfg.gamma**cfg.T, cfg.beta)
        # perturbations wider than the Box pile up on its bounds, where the env may never go
        at_bounds = float(np.mean(np.any((s0 <= self.obs_low) | (s0 >= self.obs_high), axis=1)))
        return {"J": float(J), "sigma": float(sigma), "value_loss": float(v_loss), "explained_variance": ev,
                "s0_at_bounds": at_bounds, "value_loop_gain": gain}

    def train(self, env: gymnasium.Env, episodes: int | None = None, *,
              on_episode: Callable[[dict], None] | None = None, on_progress: Progress | None = None,
              info_keys: tuple[str, ...] = ()) -> list[dict]:
        """Run Algorithm 1 for `episodes` (default Config.K) more episodes; one record per episode.

        A record holds episode (1-based), return, steps, goal_steps, mean_<key> for `info_keys`, model_loss, J,
        sigma, value_loss, explained_variance (value.explained_variance of V on fresh UCB targets after the
        episode's B iterations; near 1 for a flat V too if they spread much less than value_std_floor), s0_at_bounds
        (the fraction of the last batch's s0 with a coordinate on or beyond a bound of the observation Box),
        value_loop_gain (value.value_loop_gain on that batch; both with V's own V(s_T), also where the targets
        use the slow copy V') and seconds; `on_episode(record)` is called after each.
        """
        for name in ("observation_space", "action_space"):
            check_same_box(getattr(env, name), getattr(self, name), f"env {name}")
        episodes = self.config.K if episodes is None else check_int(episodes, "train episodes", 0)
        if isinstance(info_keys, str) or not all(isinstance(key, str) for key in info_keys):
            raise ValueError(f"train: expected info_keys to be a tuple of str, got {info_keys!r}")
        records = []
        for _ in range(episodes):  # the keys of each record: record_keys(info_keys)
            start = time.perf_counter()
            record = {"episode": self.episode + 1, **self.collect(env, on_progress, info_keys)}
            if on_progress is not None:
                on_progress("model", 0, 1)
            record["model_loss"] = self.train_model()
            record.update(self.improve(on_progress))
            record["seconds"] = time.perf_counter() - start
            self.episode += 1
            records.append(record)
            if on_episode is not None:
                on_episode(record)
        return records

    def networks(self) -> dict[str, Params]:
        """The parameters of the policy, V and the M particles, by name (checkpoint.save_checkpoint saves them)."""
        return {"policy": self.policy, "value": self.value, "model": self.model}

    def optimisers(self) -> dict[str, AdamState]:
        """The Adam states of the same three, by the same names (the slow copy value_target has none)."""
        return {"policy": self.policy_opt, "value": self.value_opt, "model": self.model_opt}
