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

Reading and checking cases (`check_case`, `net_params`, ...) lives in dove_ref.oracle_cases, making them
(`random_case`) in dove_ref.oracle_random, comparison (`compare`, `discrepancies`, `select`, ...) in
dove_ref.oracle_compare, files and the command line (`export`, `load`, `main`, ...) in dove_ref.oracle_files;
this module re-exports them (see __all__).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dove_ref.adam import AdamState, adam_step
from dove_ref.ensemble import model_loss
from dove_ref.mlp import trainable_keys
from dove_ref.networks import squash_penalty
from dove_ref.oracle_cases import NETS, Case, adam_keys, check_case, net_params
from dove_ref.oracle_compare import Discrepancy, compare, discrepancies, format_table, select
from dove_ref.oracle_files import EXPECTED_PREFIX, export, load, load_npz, load_reference, main, save_npz
from dove_ref.oracle_random import random_case
from dove_ref.rollout import ucb_rollout, ucb_rollout_backward
from dove_ref.value import value_loss

# The public API. NETS, Case, adam_keys, check_case, net_params come from dove_ref.oracle_cases;
# random_case from dove_ref.oracle_random;
# Discrepancy, compare, discrepancies, format_table, select from dove_ref.oracle_compare;
# EXPECTED_PREFIX, export, load, load_npz, load_reference, main, save_npz from dove_ref.oracle_files.
__all__ = [
    "CASE_KEYS", "EXPECTED_PREFIX", "FORMAT_VERSION", "GOLDEN_CASES", "NETS", "OUTPUT_KEYS", "Case", "Discrepancy",
    "adam_keys", "check_case", "compare", "discrepancies", "evaluate", "export", "format_table", "key_table", "load",
    "load_npz", "load_reference", "main", "net_params", "output_keys", "random_case", "save_npz", "select",
    "write_golden",
]


FORMAT_VERSION = 2
"""Version of the contract (keys, shapes, formulas, random_case's draws). Any change to what `evaluate`
computes, to the keys or to the arrays `random_case` draws for a seed bumps it and regenerates the golden files
(`python -m dove_ref.oracle golden tests/golden`); the README's oracle section lists the versions."""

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
    "gamma": ("()", "discount factor, in [0, 1)"),
    "beta": ("()", "optimism: ucb = mu + beta * sigma, >= 0 (0: greedy)"),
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
    "adam/lr": ("()", "learning rate, > 0"),
    "adam/beta1": ("()", "first-moment decay, in [0, 1)"),
    "adam/beta2": ("()", "second-moment decay, in [0, 1)"),
    "adam/eps": ("()", "added to sqrt(v_hat), > 0"),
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



def key_table(keys: Mapping[str, tuple[str, str]]) -> str:
    """A markdown table of CASE_KEYS or OUTPUT_KEYS (what the README's oracle section shows)."""
    lines = ["| key | shape | meaning |", "|---|---|---|"]
    lines += [f"| `{key}` | {shape} | {meaning} |" for key, (shape, meaning) in keys.items()]
    return "\n".join(lines)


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


# --- the reference outputs -----------------------------------------------------------------------------
def evaluate(case: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every output of OUTPUT_KEYS for `case`, computed by dove_ref's own training functions.

    The value loss's target is the ucb of this case's rollout (same policy). In training,
    `iteration.policy_value_step` first takes the policy's Adam step on -(dJ - dP) and then fits V to the ucb of a
    second rollout under the *updated* policy: compose evaluate's pieces the same way to reproduce it. (With
    Config.value_target_tau < 1 that ucb's V(s_T) is V's slow copy V': the ucb of a case whose value is V'.)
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
    "relu_M4_T4": {"seed": 104, "n": 3, "m": 2, "M": 4, "B": 3, "T": 4, "hidden": (4, 3), "activation": "relu",
                   "value_activation": "identity", "batch": 3},
}
"""The committed golden cases, tests/golden/{name}.npz: random_case(**kwargs), evaluated and exported."""


def write_golden(directory: str | Path) -> list[Path]:
    """(Re)generate the golden files in `directory`. Deterministic: unchanged mathematics, unchanged bytes on
    the machine that wrote them (another CPU or BLAS can change last bits of gradients; see the README)."""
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
