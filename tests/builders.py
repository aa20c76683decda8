"""Random networks and hypothesis strategies shared by the gradient and rollout tests, a small agent
ready to improve, the example scripts as importable modules, and a temporary `blocks.set_threads`.

Every network gets random, non-trivial normalisers (in_mean, in_std, out_mean, out_std) and random
biases, so that a forgotten normalisation or bias term in forward or backward changes the numbers.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np
from hypothesis import strategies as st

from dove_ref import DOVE, Config, blocks
from dove_ref.memory import initial_states
from dove_ref.mlp import ACTIVATIONS, MLPCache, Params, activation_names, init_mlp, n_layers
from dove_ref.normalizer import normalize_forward

HIDDEN_ACTIVATIONS = sorted(ACTIVATIONS)
OUTPUT_ACTIVATIONS = ["identity", "tanh"]
seeds = st.integers(0, 2**32 - 1)
dims = st.integers(1, 4)
hidden_sizes = st.lists(st.integers(1, 8), min_size=1, max_size=2).map(tuple)
activations = st.sampled_from(HIDDEN_ACTIVATIONS)
members = st.integers(1, 5)
batches = st.integers(1, 6)
horizons = st.integers(1, 5)
# gamma = 0 exactly, or >= 0.01: a gamma of 1e-55 makes gamma^t terms that no finite difference resolves.
# gamma = 0 (J from r_0 alone: no gradient through time) in about 1 example in 10, not in 1 in 4 as a one_of
# of it would give, so that most examples back-propagate through every step
gammas = st.sampled_from(range(10)).flatmap(  # integers(0, 9) would favour 0 (about 1 in 5)
    lambda k: st.just(0.0) if k == 0 else st.just(0.99) if k == 1 else st.floats(0.01, 0.999))
positive_betas = st.floats(0.1, 5.0)
eps_sigmas = st.sampled_from([1e-8, 1e-6])

TINY_AGENT = Config(
    K=2, N=25, B=3, M=3, T=3, batch_size=8, model_steps=5, model_batch_size=16,
    model_hidden=(8, 8), policy_hidden=(8,), value_hidden=(8,),
)
"""A DOVE Config small enough for a test to train in a fraction of a second."""


def random_mlp(
    rng: np.random.Generator,
    sizes: tuple[int, ...],
    hidden_activation: str,
    output_activation: str = "identity",
    members: int | None = None,
) -> Params:
    """An MLP with random weights N(0, 1/fan_in), biases N(0, 1/4) and normalisers (stds in [0.5, 2]).

    The weights are variance-preserving (init_mlp's U(-1/sqrt(d), 1/sqrt(d)) shrinks the signal by
    sqrt(3) per layer): through a T-step rollout of policy and model, smaller weights make gradients
    tiny next to the values, and central differences then measure mostly rounding."""
    d_in, d_out = sizes[0], sizes[-1]
    params = init_mlp(
        rng,
        sizes,
        hidden_activation=hidden_activation,
        output_activation=output_activation,
        members=members,
        in_mean=rng.standard_normal(d_in),
        in_std=rng.uniform(0.5, 2.0, d_in),
        out_mean=rng.standard_normal(d_out),
        out_std=rng.uniform(0.5, 2.0, d_out),
    )
    for i in range(len(sizes) - 1):
        params[f"W{i}"] = rng.standard_normal(params[f"W{i}"].shape) / np.sqrt(sizes[i])
        params[f"b{i}"] = 0.5 * rng.standard_normal(params[f"b{i}"].shape)
    return params


def random_networks(
    rng: np.random.Generator,
    n: int,
    m: int,
    M: int,
    hidden: tuple[int, ...] | tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]],
    activations: tuple[str, str, str],
    member_spread: float | None = None,
) -> tuple[Params, Params, Params]:
    """(policy, model, value) for rollouts: policy n -> m (tanh output), model M particles n + m -> n + 1,
    value n -> 1, with the hidden widths `hidden` each, or (policy's, model's, value's). `member_spread=p`
    gives every particle member 0's weights plus p * N(0, 1) noise (p = 0: identical particles, zero
    ensemble spread); None: independent particles."""
    policy_act, model_act, value_act = activations
    per_network = bool(hidden) and isinstance(hidden[0], tuple)  # () is no hidden layer, in all three
    policy_hidden, model_hidden, value_hidden = hidden if per_network else (hidden,) * 3
    policy = random_mlp(rng, (n, *policy_hidden, m), policy_act, "tanh")
    model = random_mlp(rng, (n + m, *model_hidden, n + 1), model_act, members=M)
    if member_spread is not None:
        for key in (k for k in model if k[0] in "Wb" and k[1:].isdigit()):
            base = np.broadcast_to(model[key][:1], model[key].shape)
            model[key] = base + member_spread * rng.standard_normal(base.shape)
    value = random_mlp(rng, (n, *value_hidden, 1), value_act)
    return policy, model, value


def relu_signs(pairs: list[tuple[MLPCache, str]]) -> np.ndarray:
    """Signs (z > 0) of every hidden pre-activation of the (cache, hidden activation) pairs that use relu."""
    parts = [(z > 0.0).ravel() for cache, act in pairs if act == "relu" for z in cache.kept[:-1]]
    return np.concatenate(parts) if parts else np.zeros(0, bool)


class KinkWatch:
    """Detects a finite-difference stencil that crosses a relu kink.

    relu is piecewise linear: central differences are exact inside one linear piece and meaningless
    across a kink. Instead of a margin on |z| (too many pre-activations in a rollout, and a perturbation
    of a policy weight moves them by amounts that are hard to bound), every evaluation made by the finite
    differences reports its relu sign pattern; an example whose stencil changed any sign is rejected.
    """

    def __init__(self, pairs: list[tuple[MLPCache, str]]):
        self.base = relu_signs(pairs)
        self.crossed = False

    def see(self, pairs: list[tuple[MLPCache, str]]) -> None:
        if not np.array_equal(relu_signs(pairs), self.base):
            self.crossed = True


ROOT = Path(__file__).resolve().parents[1]
"""The checkout's root: README.md, examples/, envs/."""
EXAMPLES = ROOT / "examples"


def reference_forward(params, x):
    """mlp.forward as the whole-array expressions of its module docstring (no blocks, no threads): y, and the
    cache (each layer's input, each layer's pre-activation z, the output activation's value)."""
    hidden, output = activation_names(params)
    k = n_layers(params) - 1
    h = normalize_forward(x, params["in_mean"], params["in_std"])
    inputs, pre = [], []
    for i in range(k + 1):
        inputs.append(h)
        z = h @ params[f"W{i}"] + params[f"b{i}"]
        pre.append(z)
        h = ACTIVATIONS[output if i == k else hidden].f(z)
    return params["out_mean"] + params["out_std"] * h, (inputs, pre, h)


def load_example(name: str) -> ModuleType:
    """examples/<name>.py as the module `name` (importable by name, as the benchmark's torch child needs)."""
    if str(EXAMPLES) not in sys.path:
        sys.path.insert(0, str(EXAMPLES))
    return importlib.import_module(name)


@contextmanager
def elementwise_threads(n: int) -> Iterator[None]:
    """`blocks.set_threads(n)` inside the block; the previous count again after it, whatever happens."""
    previous = blocks.set_threads(n)
    try:
        yield
    finally:
        blocks.set_threads(previous)


def ready_agent(cfg: Config = TINY_AGENT) -> tuple[DOVE, np.ndarray]:
    """A DOVE agent on Pendulum-v1 after one episode and its model fit, and a batch s0 (8, 3) of initial states."""
    env = gym.make("Pendulum-v1")
    agent = DOVE(env.observation_space, env.action_space, cfg)
    agent.collect(env)
    agent.train_model()
    return agent, initial_states(agent.memory, np.random.default_rng(0), 8, 1.0, agent.start_floor)
