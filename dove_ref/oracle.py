"""The numerical oracle: DOVE's mathematics as a documented function from arrays to arrays.

A *case* is a flat dict of float64 arrays (it saves as one `.npz`) holding the three networks, the
rollout inputs, a model-learning batch and an Adam state. `evaluate(case)` returns the rollout
outputs of eqs. (3)-(5), the gradient of J by BPTT, the losses of eqs. (1) and (6) with their
gradients, and one Adam step, every one computed by the functions the agent trains with. Another
implementation (PyTorch, JAX, CUDA) computes the same keys from the same case and `compare`s.

    case = random_case(0, n=3, m=1, M=5, B=8, T=10, hidden=(32, 32), activation="swish")
    compare(evaluate(case), theirs(case), rtol=1e-10)

Every key, shape and formula is listed in CASE_KEYS and OUTPUT_KEYS, which the README's oracle section mirrors.
The ensemble axis is first everywhere: eta is (M, B). On the command line:

    python -m dove_ref.oracle export --seed 0 --out case.npz --n 3 --m 1 --M 5 --B 8 --T 10
    python -m dove_ref.oracle check case.npz theirs.npz
    python -m dove_ref.oracle verify tests/golden/*.npz
    python -m dove_ref.oracle golden tests/golden

Comparison (`compare`, `discrepancies`, ...) lives in dove_ref.oracle_compare, files and the command line
(`export`, `load`, `main`, ...) in dove_ref.oracle_files; this module re-exports them (see __all__).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dove_ref.adam import AdamState, adam_step
from dove_ref.ensemble import model_loss
from dove_ref.mlp import ACTIVATIONS, Params, init_mlp, n_layers, trainable_keys
from dove_ref.networks import squash_penalty
from dove_ref.oracle_compare import Discrepancy, compare, discrepancies, format_table
from dove_ref.oracle_files import EXPECTED_PREFIX, export, load, load_npz, main, save_npz
from dove_ref.rollout import ucb_rollout, ucb_rollout_backward
from dove_ref.value import value_loss

# The public API. Discrepancy, compare, discrepancies, format_table come from dove_ref.oracle_compare;
# EXPECTED_PREFIX, export, load, load_npz, main, save_npz from dove_ref.oracle_files.
__all__ = [
    "CASE_KEYS", "EXPECTED_PREFIX", "FORMAT_VERSION", "GOLDEN_CASES", "NETS", "OUTPUT_KEYS", "Case", "Discrepancy",
    "adam_keys", "check_case", "compare", "discrepancies", "evaluate", "export", "format_table", "key_table", "load",
    "load_npz", "main", "net_params", "output_keys", "random_case", "save_npz", "write_golden",
]

Case = dict[str, np.ndarray]

FORMAT_VERSION = 2
"""Version of the contract (keys, shapes, formulas). Any change to what `evaluate` computes, or to the
keys, bumps it and regenerates the golden files (`python -m dove_ref.oracle golden tests/golden`)."""

NETS = ("policy", "model", "value")
"""The networks of a case, each stored under `{net}/...` as an mlp record."""


CASE_KEYS: dict[str, tuple[str, str]] = {
    "{net}/W{i}": ("(d_i, d_{i+1}); model: (M, d_i, d_{i+1})", "weights of layer i, applied as h @ W"),
    "{net}/b{i}": ("(d_{i+1},); model: (M, 1, d_{i+1})", "bias of layer i"),
    "{net}/in_mean": ("(d_0,)", "input normalisation u = (x - in_mean) / in_std"),
    "{net}/in_std": ("(d_0,)", "input normalisation, > 0"),
    "{net}/out_mean": ("(d_out,)", "output scaling y = out_mean + out_std * g_out(z_k)"),
    "{net}/out_std": ("(d_out,)", "output scaling, > 0"),
    "{net}/hidden_activation": ("() str", "f of layers 0..k-1: tanh, swish, softplus, relu or identity"),
    "{net}/output_activation": ("() str", "g_out of layer k (random_case: tanh for policy, identity otherwise)"),
    "s0": ("(B, n)", "initial states of the rollout; every member starts from s0"),
    "T": ("() int64", "rollout horizon, >= 1"),
    "gamma": ("()", "discount factor"),
    "beta": ("()", "optimism: ucb = mu + beta * sigma"),
    "eps_sigma": ("()", "sigma = sqrt(var + eps_sigma), > 0"),
    "squash_penalty": ("()", "weight lambda of the policy's squash penalty P (Config.squash_penalty), >= 0"),
    "batch/s": ("(M, b, n)", "model-learning batch, one per member: states"),
    "batch/a": ("(M, b, m)", "model-learning batch: actions"),
    "batch/s_next": ("(M, b, n)", "model-learning batch: next states"),
    "batch/r": ("(M, b)", "model-learning batch: rewards"),
    "adam/param/{key}": ("any, same for the four adam/*/{key}", "parameters before the step"),
    "adam/grad/{key}": ("shape of adam/param/{key}", "gradient g (Adam descends it)"),
    "adam/m/{key}": ("shape of adam/param/{key}", "first moment m before the step"),
    "adam/v/{key}": ("shape of adam/param/{key}", "second moment v before the step, >= 0"),
    "adam/step": ("() int64", "steps already taken, >= 0 (this step is t = step + 1)"),
    "adam/lr": ("()", "learning rate"),
    "adam/beta1": ("()", "first-moment decay"),
    "adam/beta2": ("()", "second-moment decay"),
    "adam/eps": ("()", "added to sqrt(v_hat)"),
}
"""Every key of a case: pattern -> (shape, meaning). `net` is policy (d_0 = n, d_out = m), model
(d_0 = n + m, d_out = n + 1, ensemble-stacked over M) or value (d_0 = n, d_out = 1)."""

OUTPUT_KEYS: dict[str, tuple[str, str]] = {
    "eta": ("(M, B)", "eta_i = sum_{t=0..T-1} gamma^t r_{i,t} + gamma^T V(s_{i,T}), eq. (3); ensemble axis first"),
    "mu": ("(B,)", "mu = 1/M sum_i eta_i, eq. (4)"),
    "sigma": ("(B,)", "sigma = sqrt(1/M sum_i (eta_i - mu)^2 + eps_sigma), eqs. (4)-(5)"),
    "ucb": ("(B,)", "ucb = mu + beta * sigma, eq. (5)"),
    "J": ("()", "J = 1/B sum_b ucb_b, the policy objective of eq. (6)"),
    "dJ/policy/{key}": ("shape of policy/{key}", "dJ/d(policy/{key}) through all T steps of all M members"),
    "dJ/s0": ("(B, n)", "dJ/d(s0), summed over the members (all start at s0)"),
    "P": ("()", "P = lambda/(B m) sum_b sum_j z_bj^2, z = the policy's pre-tanh output z_k at s0 (ours)"),
    "dP/policy/{key}": ("shape of policy/{key}", "dP/d(policy/{key}); the policy step ascends J - P"),
    "L_value": ("()", "1/B sum_b (V(s0_b) - ucb_b)^2, eq. (6), target ucb held fixed"),
    "dL_value/value/{key}": ("shape of value/{key}", "dL_value/d(value/{key}), no gradient through ucb"),
    "L_model": ("()", "1/(M b) sum_i sum_k sum_j ((g_i(s_ik, a_ik) - tau_ik)_j / out_std_j)^2, eq. (1)"),
    "dL_model/model/{key}": ("shape of model/{key}", "dL_model/d(model/{key})"),
    "adam/new_param/{key}": (
        "shape of adam/param/{key}",
        "p - lr * (m' / (1 - beta1^t)) / (sqrt(v' / (1 - beta2^t)) + eps), t = step + 1",
    ),
    "adam/new_m/{key}": ("shape of adam/param/{key}", "m' = beta1 m + (1 - beta1) g"),
    "adam/new_v/{key}": ("shape of adam/param/{key}", "v' = beta2 v + (1 - beta2) g^2"),
}
"""Every key of `evaluate`'s output: pattern -> (shape, formula). Each is a float64 array. `{key}`
runs over the trainable keys W0, b0, ..., Wk, bk of the network (for adam/*: the keys of adam/param/*,
which random_case sets to the policy's)."""

_SCALARS = ("gamma", "beta", "eps_sigma", "squash_penalty", "adam/lr", "adam/beta1", "adam/beta2", "adam/eps")
_INTEGERS = ("T", "adam/step")


def key_table(keys: Mapping[str, tuple[str, str]]) -> str:
    """A markdown table of CASE_KEYS or OUTPUT_KEYS (what the README's oracle section shows)."""
    lines = ["| key | shape | meaning |", "|---|---|---|"]
    lines += [f"| `{key}` | {shape} | {meaning} |" for key, (shape, meaning) in keys.items()]
    return "\n".join(lines)


# --- reading a case ------------------------------------------------------------------------------------
def net_params(case: Mapping[str, np.ndarray], net: str) -> Params:
    """The mlp record of `net` ('policy', 'model' or 'value'): the case's `{net}/...` keys, unprefixed."""
    prefix = f"{net}/"
    return {key[len(prefix):]: value for key, value in case.items() if key.startswith(prefix)}


def _layer_order(name: str) -> tuple[int, int, bool, str]:
    # W0, b0, W1, b1, ... in layer order; any other name after them, alphabetically
    if name[:1] in ("W", "b") and name[1:].isdigit():
        return 0, int(name[1:]), name[0] == "b", ""
    return 1, 0, False, name


def adam_keys(case: Mapping[str, np.ndarray]) -> list[str]:
    """The parameter keys of the case's Adam state, in trainable order (W0, b0, W1, ...)."""
    return sorted((key[len("adam/param/"):] for key in case if key.startswith("adam/param/")), key=_layer_order)


def output_keys(case: Mapping[str, np.ndarray]) -> list[str]:
    """The concrete keys `evaluate(case)` returns, in order (OUTPUT_KEYS with {key} expanded)."""
    keys: list[str] = []
    for pattern in OUTPUT_KEYS:
        if "{key}" not in pattern:
            keys.append(pattern)
            continue
        if pattern.startswith("adam/"):
            names = adam_keys(case)
        else:
            names = trainable_keys(net_params(case, pattern.split("/")[1]))
        keys.extend(pattern.replace("{key}", name) for name in names)
    return keys


def check_case(case: Mapping[str, np.ndarray]) -> None:
    """Raise ValueError listing every missing key, wrong shape or dtype of `case` (see CASE_KEYS)."""
    problems: list[str] = []

    def need(key: str) -> np.ndarray | None:
        if key not in case:
            problems.append(f"missing key {key!r}")
            return None
        return np.asarray(case[key])

    for key in (*_SCALARS, *_INTEGERS):
        value = need(key)
        if value is None:
            continue
        want = np.integer if key in _INTEGERS else np.float64
        if value.shape != () or not np.issubdtype(value.dtype, want):
            problems.append(f"{key}: expected a 0-d {want.__name__} array, got shape {value.shape} {value.dtype}")
    for key, value in case.items():
        value = np.asarray(value)
        if value.dtype.kind == "f" and value.dtype != np.float64:
            problems.append(f"{key}: expected float64, got {value.dtype}")
    if "squash_penalty" in case and np.asarray(case["squash_penalty"]).shape == () and case["squash_penalty"] < 0:
        problems.append(f"squash_penalty: expected a value >= 0, got {float(case['squash_penalty'])}")
    if "T" in case and np.asarray(case["T"]).shape == () and int(case["T"]) < 1:
        problems.append(f"T: expected an integer >= 1, got {int(case['T'])}")

    s0 = need("s0")
    if s0 is not None and (s0.ndim != 2 or s0.shape[0] < 1):
        problems.append(f"s0: expected shape (B, n) with B >= 1, got {s0.shape}")
    n = s0.shape[1] if s0 is not None and s0.ndim == 2 else None
    policy, model = net_params(case, "policy"), net_params(case, "model")
    W_last = policy.get(f"W{n_layers(policy) - 1}")
    m = np.shape(W_last)[-1] if W_last is not None and np.ndim(W_last) == 2 else None
    M = np.shape(model["W0"])[0] if np.ndim(model.get("W0")) == 3 else None
    dims = {
        "policy": (n, m, None),
        "model": (None if n is None or m is None else n + m, None if n is None else n + 1, M),
        "value": (n, 1, None),
    }
    for net, (d_in, d_out, members) in dims.items():
        problems += _check_net(net_params(case, net), net, d_in, d_out, members)

    b = np.shape(case["batch/s"])[1] if np.ndim(case.get("batch/s")) == 3 else None
    for key, tail, names in (("batch/s", (n,), "M, b, n"), ("batch/a", (m,), "M, b, m"),
                             ("batch/s_next", (n,), "M, b, n"), ("batch/r", (), "M, b")):
        value = need(key)
        if value is not None and value.shape != (M, b, *tail):
            problems.append(f"{key}: expected shape ({names}) = {(M, b, *tail)}, got {value.shape}")

    names = adam_keys(case)
    if not names:
        problems.append("missing keys 'adam/param/{key}': the Adam state needs at least one parameter")
    for name in names:
        shape = np.shape(case[f"adam/param/{name}"])
        for part in ("grad", "m", "v"):
            value = need(f"adam/{part}/{name}")
            if value is not None and value.shape != shape:
                problems.append(f"adam/{part}/{name}: expected shape {shape} (of adam/param/{name}), got {value.shape}")
    extra = [k for k in case if k.startswith("adam/") and k.split("/")[1] in ("grad", "m", "v")
             and k.split("/", 2)[2] not in names]
    problems += [f"{k}: no matching adam/param/ key" for k in extra]
    if problems:
        raise ValueError("invalid oracle case:\n  " + "\n  ".join(problems))


def _check_net(params: Params, net: str, d_in: int | None, d_out: int | None, members: int | None) -> list[str]:
    problems: list[str] = []
    k = n_layers(params)
    if k == 0:
        return [f"missing keys '{net}/W0', '{net}/b0', ...: no layers for the {net}"]
    lead = () if net != "model" else (members,)
    for i in range(k):
        if f"W{i}" not in params or f"b{i}" not in params:
            problems.append(f"{net}: layers must be numbered W0, b0, ..., W{k - 1}, b{k - 1} without gaps")
            return problems
        W, b = np.asarray(params[f"W{i}"]), np.asarray(params[f"b{i}"])
        if W.ndim != len(lead) + 2 or (lead and W.shape[0] != members):
            what = "(M, d_in, d_out)" if lead else "(d_in, d_out)"
            problems.append(f"{net}/W{i}: expected shape {what}, got {W.shape}")
            continue
        want_b = (*lead, 1, W.shape[-1]) if lead else (W.shape[-1],)
        if b.shape != want_b:
            problems.append(f"{net}/b{i}: expected shape {want_b}, got {b.shape}")
        if i > 0 and np.ndim(params[f"W{i - 1}"]) == W.ndim and np.shape(params[f"W{i - 1}"])[-1] != W.shape[-2]:
            problems.append(f"{net}/W{i}: input size {W.shape[-2]} != output size of {net}/W{i - 1}")
    first, last = np.shape(params.get("W0")), np.shape(params.get(f"W{k - 1}"))
    if d_in is not None and first[-2:-1] != (d_in,):
        problems.append(f"{net}/W0: expected input size {d_in}, got shape {first}")
    if d_out is not None and last[-1:] != (d_out,):
        problems.append(f"{net}/W{k - 1}: expected output size {d_out}, got shape {last}")
    for key, size in (("in_mean", first[-2:-1]), ("in_std", first[-2:-1]), ("out_mean", last[-1:]),
                      ("out_std", last[-1:])):
        if key not in params:
            problems.append(f"missing key '{net}/{key}'")
        elif np.shape(params[key]) != size:
            problems.append(f"{net}/{key}: expected shape {size}, got {np.shape(params[key])}")
    for key in ("hidden_activation", "output_activation"):
        if key not in params:
            problems.append(f"missing key '{net}/{key}'")
        elif np.shape(params[key]) != () or str(params[key]) not in ACTIVATIONS:
            problems.append(f"{net}/{key}: expected a 0-d string in {sorted(ACTIVATIONS)}, got {params[key]!r}")
    return problems


# --- making cases --------------------------------------------------------------------------------------
def random_case(
    seed: int,
    *,
    n: int = 3,
    m: int = 2,
    M: int = 3,
    B: int = 4,
    T: int = 3,
    hidden: tuple[int, ...] = (8,),
    activation: str = "tanh",
    batch: int = 5,
    policy_hidden: tuple[int, ...] | None = None,
    model_hidden: tuple[int, ...] | None = None,
    value_hidden: tuple[int, ...] | None = None,
    policy_activation: str | None = None,
    model_activation: str | None = None,
    value_activation: str | None = None,
    gamma: float | None = None,
    beta: float | None = None,
    eps_sigma: float | None = None,
    squash_penalty: float | None = None,
) -> Case:
    """A reproducible random case: n state dims, m action dims, M members, B initial states, horizon T.

    `hidden` and `activation` apply to all three networks unless overridden per network; `batch` is the
    per-member size b of the model-learning batch. Every normaliser has non-trivial means and stds and
    every bias is non-zero, so a forgotten normalisation or bias shows. gamma, beta, eps_sigma and
    squash_penalty are drawn from the seed's stream unless given. The policy's output is tanh-scaled (out_mean, out_std:
    centre and half-range of an action box), model and value outputs are identity. The Adam state is
    on the policy's keys: parameters = the policy's, with random gradient, moments and step >= 1.
    """
    for name, value in (("n", n), ("m", m), ("M", M), ("B", B), ("T", T), ("batch", batch)):
        if not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"random_case: expected {name} to be an integer >= 1, got {value!r}")
    rng = np.random.default_rng(seed)

    def network(sizes: tuple[int, ...], act: str, out_act: str, members: int | None,
                out_mean_scale: float, out_std_range: tuple[float, float]) -> Params:
        d_in, d_out = sizes[0], sizes[-1]
        params = init_mlp(
            rng, sizes, hidden_activation=act, output_activation=out_act, members=members,
            in_mean=rng.normal(0.0, 1.0, d_in), in_std=rng.uniform(0.5, 2.0, d_in),
            out_mean=rng.normal(0.0, out_mean_scale, d_out), out_std=rng.uniform(*out_std_range, d_out),
        )
        for i in range(len(sizes) - 1):  # init_mlp's biases are 0: make them show
            params[f"b{i}"] = rng.normal(0.0, 0.3, params[f"b{i}"].shape)
        return params

    def pick(override, default):
        return default if override is None else override

    nets = {
        "policy": network((n, *pick(policy_hidden, hidden), m), pick(policy_activation, activation), "tanh",
                          None, 1.0, (0.5, 2.0)),
        # small state increments keep T-step rollouts in range; the reward row is rescaled below
        "model": network((n + m, *pick(model_hidden, hidden), n + 1), pick(model_activation, activation),
                         "identity", M, 0.1, (0.1, 0.4)),
        "value": network((n, *pick(value_hidden, hidden), 1), pick(value_activation, activation), "identity",
                         None, 1.0, (0.5, 2.0)),
    }
    nets["model"]["out_mean"][n] = rng.normal(0.0, 1.0)
    nets["model"]["out_std"][n] = rng.uniform(0.5, 2.0)
    case: Case = {f"{net}/{key}": value for net, params in nets.items() for key, value in params.items()}
    case["s0"] = rng.normal(0.0, 1.0, (B, n))
    case["T"] = np.array(T, dtype=np.int64)
    case["gamma"] = np.array(rng.uniform(0.8, 0.99) if gamma is None else gamma, dtype=np.float64)
    case["beta"] = np.array(rng.uniform(0.5, 2.5) if beta is None else beta, dtype=np.float64)
    case["eps_sigma"] = np.array(10.0 ** rng.uniform(-3, -1) if eps_sigma is None else eps_sigma, dtype=np.float64)
    s = rng.normal(0.0, 1.0, (M, batch, n))
    case["batch/s"] = s
    case["batch/a"] = rng.normal(0.0, 1.0, (M, batch, m))
    case["batch/s_next"] = s + rng.normal(0.0, 0.3, (M, batch, n))
    case["batch/r"] = rng.normal(0.0, 1.0, (M, batch))
    for key in trainable_keys(nets["policy"]):
        shape = nets["policy"][key].shape
        case[f"adam/param/{key}"] = nets["policy"][key].copy()
        case[f"adam/grad/{key}"] = rng.normal(0.0, 1.0, shape)
        case[f"adam/m/{key}"] = rng.normal(0.0, 0.3, shape)
        case[f"adam/v/{key}"] = rng.uniform(0.1, 1.0, shape)
    case["adam/step"] = np.array(rng.integers(1, 20), dtype=np.int64)
    case["adam/lr"] = np.array(10.0 ** rng.uniform(-3, -1.5))
    case["adam/beta1"] = np.array(rng.uniform(0.8, 0.95))
    case["adam/beta2"] = np.array(rng.uniform(0.95, 0.9999))
    case["adam/eps"] = np.array(10.0 ** rng.uniform(-6, -3))
    case["squash_penalty"] = np.array(rng.uniform(0.01, 1.0) if squash_penalty is None else squash_penalty,
                                      dtype=np.float64)
    check_case(case)
    return case


# --- the reference outputs -----------------------------------------------------------------------------
def evaluate(case: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every output of OUTPUT_KEYS for `case`, computed by dove_ref's own training functions.

    The value loss's target is the ucb of this case's rollout (same policy). In training,
    `agent.policy_value_step` first takes the policy's Adam step on -(dJ - dP) and then fits V to the ucb of a
    second rollout under the *updated* policy: compose evaluate's pieces the same way to reproduce it.
    """
    check_case(case)
    policy, model, value = (net_params(case, net) for net in NETS)
    s0 = np.asarray(case["s0"])
    kw = {"T": int(case["T"]), "gamma": float(case["gamma"]), "beta": float(case["beta"]),
          "eps_sigma": float(case["eps_sigma"])}
    out: dict[str, np.ndarray] = {}
    rollout, cache = ucb_rollout(policy, model, value, s0, **kw)
    out.update(eta=rollout.eta, mu=rollout.mu, sigma=rollout.sigma, ucb=rollout.ucb, J=np.asarray(rollout.J))
    d_policy, d_s0 = ucb_rollout_backward(policy, model, value, rollout, cache)
    out.update({f"dJ/policy/{key}": d_policy[key] for key in trainable_keys(policy)})
    out["dJ/s0"] = d_s0
    P, d_P = squash_penalty(policy, s0, float(case["squash_penalty"]))
    out["P"] = np.asarray(P)
    out.update({f"dP/policy/{key}": d_P[key] for key in trainable_keys(policy)})
    L_value, d_value = value_loss(value, s0, rollout.ucb)
    out["L_value"] = np.asarray(L_value)
    out.update({f"dL_value/value/{key}": d_value[key] for key in trainable_keys(value)})
    L_model, d_model = model_loss(model, case["batch/s"], case["batch/a"], case["batch/s_next"], case["batch/r"])
    out["L_model"] = np.asarray(L_model)
    out.update({f"dL_model/model/{key}": d_model[key] for key in trainable_keys(model)})
    keys = adam_keys(case)
    state = AdamState(m={k: case[f"adam/m/{k}"] for k in keys}, v={k: case[f"adam/v/{k}"] for k in keys},
                      step=int(case["adam/step"]))
    new_params, new_state = adam_step(
        {k: case[f"adam/param/{k}"] for k in keys}, {k: case[f"adam/grad/{k}"] for k in keys}, state,
        lr=float(case["adam/lr"]), beta1=float(case["adam/beta1"]), beta2=float(case["adam/beta2"]),
        eps=float(case["adam/eps"]),
    )
    out.update({f"adam/new_param/{k}": new_params[k] for k in keys})
    out.update({f"adam/new_m/{k}": new_state.m[k] for k in keys})
    out.update({f"adam/new_v/{k}": new_state.v[k] for k in keys})
    out = {key: np.asarray(value, dtype=np.float64) for key, value in out.items()}
    assert list(out) == output_keys(case), "evaluate's keys drifted from OUTPUT_KEYS"
    return out


# --- golden cases --------------------------------------------------------------------------------------
GOLDEN_CASES: dict[str, dict] = {
    "tanh_M1_T1": {"seed": 101, "n": 2, "m": 1, "M": 1, "B": 3, "T": 1, "hidden": (4,), "activation": "tanh",
                   "batch": 3},
    "swish_M3_T3": {"seed": 102, "n": 3, "m": 2, "M": 3, "B": 4, "T": 3, "hidden": (5,), "activation": "swish",
                    "batch": 4},
    "mixed_M2_T2": {"seed": 103, "n": 2, "m": 2, "M": 2, "B": 2, "T": 2, "hidden": (3, 4),
                    "activation": "softplus", "policy_activation": "tanh", "model_activation": "swish",
                    "value_hidden": (3,), "batch": 3},
}
"""The committed golden cases, tests/golden/{name}.npz: random_case(**kwargs), evaluated and exported."""


def write_golden(directory: str | Path) -> list[Path]:
    """(Re)generate the golden files in `directory`. Deterministic: unchanged mathematics, unchanged bytes."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, kwargs in GOLDEN_CASES.items():
        path = directory / f"{name}.npz"
        export(path, random_case(**kwargs))
        paths.append(path)
    return paths


if __name__ == "__main__":
    sys.exit(main())
