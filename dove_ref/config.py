"""`Config`: every hyperparameter of DOVE in one frozen dataclass.

Field names are the paper's symbols where it has one (M, T, beta, gamma, K, N, B). The paper's
Appendix A is not public: every default below is ours, most taken from a throwaway prototype on the
sparse pendulum (its notes are not in this repository; the README's "Sparse pendulum" measures the traps
they name), the learning rates from a check on the dense Pendulum-v1; each field's docstring says where
its value comes from.

Note on B: in the paper, and here, `B` is Algorithm 1's number of batches (policy/value iterations)
per episode. The number of initial states in one batch is `batch_size`; array shapes such as
`s0 (B, n)` in docstrings use B for that batch dimension.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from dove_ref.checks import beyond_float64, is_int, is_real
from dove_ref.mlp import ACTIVATIONS


@dataclass(frozen=True)
class Config:
    # --- Algorithm 1 -------------------------------------------------------------------------------
    K: int = 25
    """Episodes (Algorithm 1, outer loop). Ours: on the sparse pendulum (seeds 0-4) the last seed to
    swing up and hold (seed 0) does so in episodes 23-25 on the Xeon and the AMD of the README; at K = 21 it
    ended at 0 of 200 goal steps on one of them, and at K = 20 at 42 on the other. On its AMD-Zen5, with
    the Haswell kernels that its environment sets, seed 0 first holds in episode 27 ("On another machine")."""
    N: int | None = None
    """Environment steps per episode (Algorithm 1) at most, as the env may end one earlier. None: the env's
    time limit (`spec.max_episode_steps`); an env without one needs N."""
    B: int = 100
    """Policy/value iterations per episode (Algorithm 1, 'for b <- 1 to B'). Ours (prototype: 50 was worse)."""
    # --- Ensemble rollouts and the UCB objective, eqs. (2)-(5) ----------------------------------------
    M: int = 5
    """Ensemble size: particles {f_i, r_i}, eq. (3). The paper uses M = 5 (section 7)."""
    T: int = 10
    """Rollout horizon of eqs. (2)-(3). Ours: 10 pendulum steps = 0.5 s, the bound of the paper's horizons
    (section 7.2: T < 0.5 s), not below it."""
    gamma: float = 0.99
    """Discount factor of eqs. (2)-(3), in [0, 1)."""
    beta: float = 2.0
    """Optimism: eta_UCB = mu + beta * sigma, eq. (5). beta = 0 is the greedy DVE baseline."""
    eps_sigma: float = 1e-8
    """Ours (eq. (5) has sigma = sqrt(var)): sigma = sqrt(var + eps_sigma), so sigma's gradient exists at zero
    ensemble spread; 1e-8 raises sigma by at most 1e-4."""
    batch_size: int = 128
    """Initial states per batch (the B of array shapes s0 (B, n)), sampled from memory (Algorithm 1)."""
    perturb_scale: float = 2.0
    """Initial conditions: s0 = s + perturb_scale * spread * N(0, 1), s from memory (Algorithm 1), then
    mapped by the task's projection if it has one (the pendulum's: onto the unit circle, its velocity left
    unbounded), else clipped to the observation Box (DOVE.initial_states). Ours: on the sparse pendulum,
    measured before it had its projection (squash_penalty 0.01), 1.0 left seeds 1 and 4 without reward for 8
    episodes; 2.0 found it in all 5 seeds by episode 4."""
    perturb_floor: float = 0.05
    """spread = max(std(memory), perturb_floor * observation scale), so a memory of one state at rest
    still gives initial conditions around it (observation scale: half the Box range, or 1 if infinite)."""
    perturb_cap: float = float("inf")
    """Ours, not the paper's: the perturbation's std per dimension is at most perturb_cap * observation
    scale (memory.py). inf (default): no cap. On the car, once memory spans the valley, perturb_scale 4
    gives a std wider than the Box and 90% of the initial conditions lie on its bounds; capped at 0.25,
    fewer seeds reach the goal and more of those that do stay (examples/probes.md, "Initial conditions ...")."""
    unperturbed_fraction: float = 0.0
    """Ours, not the paper's: this fraction of each batch of initial conditions (rounded to rows) are
    states of memory themselves, the rest perturbed as above; 0 (default): all perturbed (Algorithm 1)."""
    # --- Model learning, eq. (1) -----------------------------------------------------------------------
    model_hidden: tuple[int, ...] = (128, 128)
    """Hidden widths of each particle's network g_i = {f_i, r_i}, eq. (1)."""
    model_activation: str = "swish"
    """Hidden activation of the model networks g_i, eq. (1)."""
    model_lr: float = 1e-3
    """Adam learning rate for eq. (1)."""
    model_steps: int = 300
    """Minibatch Adam steps on eq. (1) per episode (warm-started from the previous episode's weights)."""
    model_batch_size: int = 256
    """Minibatch size for eq. (1); each particle draws its own batch order."""
    input_std_floor: float = 0.1
    """Model input normalisation in eq. (1): std >= input_std_floor * scale (observation scale, action
    half-range)."""
    target_std_floor: float = 0.05
    """Model target normalisation of s' - s in eq. (1): std >= target_std_floor * observation scale."""
    reward_std_floor: float = 1.0
    """Model target normalisation of r in eq. (1): std >= reward_std_floor. It sets the scale at which particles
    disagree about rewards where there is no data: our prior that unexplored rewards are of order 1."""
    # --- Policy and optimistic value function, eq. (6) -------------------------------------------------
    policy_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the deterministic policy pi_theta of eqs. (2) and (6)."""
    policy_activation: str = "tanh"
    """Hidden activation of the policy pi_theta, eq. (2) (its output is tanh-squashed into the action box)."""
    policy_lr: float = 3e-3
    """Adam learning rate for max_theta eta_UCB, eq. (6). Ours: on Pendulum-v1 with a model fitted to
    8,000 random transitions, 500 iterations at 1e-3 left the return at -1511; at 3e-3, -178 after 400."""
    policy_init_scale: float = 1e-4
    """Scale of the last-layer weights of pi_theta (eq. 2) at init: the initial policy produces no visible motion
    (actions within 1e-3 of the box centre), as in the paper's pendulum (section 7.1)."""
    squash_penalty: float = 0.01
    """Ours, not the paper's: the policy step ascends J - squash_penalty * mean(z^2) over s0, z the
    policy's pre-tanh output. Without it the first episode's optimism drives z to ~4.8 (tanh' ~ 3e-4)
    and the policy stays at full torque for good: the constant-torque trap (README, "Sparse pendulum")."""
    clip_rollout_states: bool = False
    """Ours, not the paper's: clip every state the particles predict in a rollout (eqs. 2-3) to the
    observation Box where it is bounded, as the env clips its own (the gradient is 0 where a bound
    applies). Off by default, the paper's rollout. On the car with beta 4 (seed 1, after episode 9) the
    unclipped particles reached x = -34 and |v| = 3.3 (Box: x in [-1.2, 0.6], |v| <= 0.07)."""
    value_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the optimistic value function V_nu of eqs. (3) and (6)."""
    value_activation: str = "tanh"
    """Hidden activation of the value function V_nu, eqs. (3) and (6)."""
    value_lr: float = 3e-3
    """Adam learning rate for min_nu (eta_UCB - V_nu(s0))^2, eq. (6); at 1e-3 V lagged its targets."""
    value_steps: int = 1
    """Ours, not the paper's: value steps (eq. 6) per policy step, each against the UCB targets recomputed
    under the V that the previous one left (with value_target_tau < 1, under the slow copy V', the same in
    every step); 1 (default): one, as Algorithm 1. On the car, with 5, V's
    explained variance had medians of 0.67-0.75 per seed (with 1: -0.26 to 0.34) and every seed found
    the goal (examples/probes.md, "More value steps")."""
    value_target_tau: float = 1.0
    """Ours, not the paper's: the value targets' V(s_T) (eqs. 3-5 in eq. 6) is a slow copy V' of V, moved
    V' <- (1 - tau) V' + tau V after each iteration (value.polyak_average), as fitted value iteration
    holds the previous V still; the policy step always uses V. 1 (default): V itself, as Algorithm 1.
    Reacher-v5's task has 0.01: with 1, V and the policy can chase each other to full torque within one
    episode's training (README, "Reacher-v5")."""
    value_init_scale: float = 1e-2
    """Scale of the last-layer weights of V_nu (eqs. 3 and 6) at init: V starts near 0."""
    value_std_floor: float = 1.0
    """Ours, not the paper's: V's output scaling is refitted every episode to the mean and std of the UCB
    targets (eq. 6), with std >= value_std_floor, preserving V (value.rescale_value_output): values of any
    size learn alike."""
    divergence_factor: float = 1000.0
    """Ours: a policy step whose J (eq. 6) exceeds divergence_factor * R / (1 - gamma) in absolute value,
    R = max(largest absolute reward in memory, reward_std_floor), stops the run (DivergenceError): R / (1 -
    gamma) bounds the discounted return that the data and the reward prior allow, and the factor leaves
    room for the optimism. The task Configs' runs of K episodes in the README stay below 4e4 (below 1/10
    of the bound); the car's, continued to 20 episodes, stop on it in every seed (episodes 14-20)."""
    # --- Adam (all networks) ---------------------------------------------------------------------------
    adam_beta1: float = 0.9
    """Adam's first-moment decay (PyTorch default)."""
    adam_beta2: float = 0.999
    """Adam's second-moment decay (PyTorch default)."""
    adam_eps: float = 1e-8
    """Adam's epsilon, added to sqrt(v_hat) (PyTorch default)."""
    # --- Reproducibility -------------------------------------------------------------------------------
    seed: int = 0
    """Root seed: every random stream of a run is spawned from np.random.SeedSequence(seed)."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):  # types first, so that every range check below compares numbers
            value = getattr(self, field.name)
            if field.type == "float" and not is_real(value):
                raise ValueError(f"Config.{field.name}: expected a number, got {value!r}")
            if field.type == "float" and beyond_float64(value):
                raise ValueError(f"Config.{field.name}: expected a number within float64's range, "
                                 f"got an integer of {abs(value).bit_length()} bits")
            if isinstance(value, (np.integer, np.floating)):  # NumPy scalars as Python numbers, for JSON
                object.__setattr__(self, field.name, value.item())
        positive_ints = ["K", "B", "M", "T", "batch_size", "model_steps", "model_batch_size", "value_steps"]
        for name in positive_ints:
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise ValueError(f"Config.{name}: expected an integer >= 1, got {value!r}")
        if self.N is not None and (not is_int(self.N) or self.N < 1):
            raise ValueError(f"Config.N: expected None or an integer >= 1, got {self.N!r}")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"Config.gamma: expected a value in [0, 1), got {self.gamma!r}")
        if not 0.0 <= self.beta < float("inf"):  # also rejects NaN
            raise ValueError(f"Config.beta: expected a finite beta >= 0 (beta = 0 is greedy), got {self.beta!r}")
        positive = ["eps_sigma", "perturb_floor", "model_lr", "input_std_floor", "target_std_floor",
                    "reward_std_floor", "policy_lr", "policy_init_scale", "value_lr", "value_init_scale",
                    "value_std_floor",
                    "adam_eps"]
        for name in positive:
            value = getattr(self, name)
            if not 0.0 < value < float("inf"):
                raise ValueError(f"Config.{name}: expected a finite value > 0, got {value!r}")
        for name in ("divergence_factor", "perturb_cap"):  # inf turns the check or the cap off; NaN is rejected
            if not getattr(self, name) > 0.0:
                raise ValueError(f"Config.{name}: expected a value > 0 (inf: off), got {getattr(self, name)!r}")
        if not 0.0 <= self.unperturbed_fraction <= 1.0:
            raise ValueError(
                f"Config.unperturbed_fraction: expected a value in [0, 1], got {self.unperturbed_fraction!r}"
            )
        if not 0.0 < self.value_target_tau <= 1.0:
            raise ValueError(f"Config.value_target_tau: expected a value in (0, 1], got {self.value_target_tau!r}")
        for name in ("perturb_scale", "squash_penalty"):
            if not 0.0 <= getattr(self, name) < float("inf"):
                raise ValueError(f"Config.{name}: expected a finite value >= 0, got {getattr(self, name)!r}")
        for name in ("adam_beta1", "adam_beta2"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"Config.{name}: expected a value in [0, 1), got {getattr(self, name)!r}")
        for name in ("model_hidden", "policy_hidden", "value_hidden"):
            widths = getattr(self, name)
            if not isinstance(widths, tuple) or not all(is_int(w) and w >= 1 for w in widths):
                raise ValueError(f"Config.{name}: expected a tuple of integers >= 1, got {widths!r}")
            object.__setattr__(self, name, tuple(int(w) for w in widths))  # NumPy integers too, for JSON
        for name in ("model_activation", "policy_activation", "value_activation"):
            if not isinstance(getattr(self, name), str) or getattr(self, name) not in ACTIVATIONS:
                raise ValueError(
                    f"Config.{name}: expected one of {sorted(ACTIVATIONS)}, got {getattr(self, name)!r}"
                )
        if not isinstance(self.clip_rollout_states, bool):
            raise ValueError(f"Config.clip_rollout_states: expected True or False, got {self.clip_rollout_states!r}")
        if not is_int(self.seed) or self.seed < 0:
            raise ValueError(f"Config.seed: expected an integer >= 0, got {self.seed!r}")

    @property
    def rollout_kwargs(self) -> dict[str, float]:
        """T, gamma, beta, eps_sigma: the constants of eqs. (2)-(5), as keyword arguments of the rollout."""
        return {"T": self.T, "gamma": self.gamma, "beta": self.beta, "eps_sigma": self.eps_sigma}

    @property
    def adam_kwargs(self) -> dict[str, float]:
        """beta1, beta2, eps: the keyword arguments of `adam.adam_step` for every network."""
        return {"beta1": self.adam_beta1, "beta2": self.adam_beta2, "eps": self.adam_eps}

    def to_dict(self) -> dict:
        """Every field as strict JSON takes it (config.json, checkpoints): tuples as lists, and an infinite
        value (perturb_cap's default) as the string "inf" or "-inf", since strict JSON has no Infinity."""
        def plain(v: object) -> object:
            if isinstance(v, float) and np.isinf(v):
                return "inf" if v > 0 else "-inf"
            return list(v) if isinstance(v, tuple) else v

        return {k: plain(v) for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> Config:
        """Inverse of `to_dict`; also reads the bare Infinity of older files (Python's json reads it as a
        float). Unknown keys raise ValueError."""
        if not isinstance(data, Mapping):  # a list's entries would be read as field names
            raise ValueError(f"Config.from_dict: expected a mapping of field names to values (as to_dict gives), got "
                             f"{type(data).__name__} {data!r:.60}")
        fields = {f.name: f.type for f in dataclasses.fields(cls)}
        unknown = set(data) - set(fields)
        if unknown:
            raise ValueError(f"Config: unknown fields {sorted(unknown, key=str)}")  # key: names of mixed types too

        def typed(k: str, v: object) -> object:
            if fields[k] == "float" and v in ("inf", "-inf"):
                return float(v)
            return tuple(v) if isinstance(v, list) else v

        return cls(**{k: typed(k, v) for k, v in data.items()})


def field_docs() -> dict[str, str]:
    """Each Config field's docstring, read from this file's source (for --help and the README)."""
    import ast
    import inspect
    import itertools

    tree = ast.parse(inspect.getsource(Config))
    body = tree.body[0].body
    docs = {}
    for node, after in itertools.pairwise(body):
        if isinstance(node, ast.AnnAssign) and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
            docs[node.target.id] = " ".join(str(after.value.value).split())
    return docs
