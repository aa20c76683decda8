"""An independent PyTorch implementation of DOVE's oracle contract, checked against `dove_ref.oracle`.

Written from the "Use as an oracle" section of the README only: float64 tensors, autograd for every
gradient, `torch.optim.Adam` for the optimiser step; the networks and the rollout are `torch_dove`'s,
which the benchmark's PyTorch step uses too. It uses none of dove_ref's mathematics; `dove_ref.oracle`
only makes the cases (`random_case`), the reference outputs (`evaluate`) and measures the errors
(`discrepancies`, `compare`).

    python examples/torch_oracle.py                       # prints the largest relative error per key and case
    python examples/torch_oracle.py tests/golden/*.npz    # and each golden file, against its stored outputs

Exits 1 if any key of any case is off by more than 1e-10 relative (or missing, or of a wrong shape or
dtype). Needs `pip install torch`; torch is not a dependency of dove-ref.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from torch_dove import Net, squash_penalty, torch, ucb_rollout  # it exits with the install command without torch

from dove_ref import oracle, oracle_files

RTOL = 1e-10
"""Largest accepted relative error (max |torch - numpy| / max |numpy| per key)."""

CASES: list[dict] = [
    {"seed": 0, "n": 3, "m": 1, "M": 5, "B": 8, "T": 10, "hidden": (32, 32), "activation": "swish", "batch": 16},
    {"seed": 1, "n": 2, "m": 2, "M": 1, "B": 3, "T": 1, "hidden": (4,), "activation": "tanh", "batch": 2},
    {"seed": 2, "n": 11, "m": 3, "M": 4, "B": 6, "T": 5, "hidden": (16,), "activation": "softplus",
     "policy_activation": "tanh", "batch": 7},
    {"seed": 3, "n": 4, "m": 2, "M": 2, "B": 5, "T": 3, "hidden": (8, 8, 8), "activation": "relu",
     "model_activation": "swish", "value_hidden": (6,), "batch": 4},
]
"""Random cases of different sizes, depths and activations (M = 1 and M > 1, T = 1 and T > 1)."""


def torch_evaluate(case: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every output key of the contract, computed with torch autograd in float64."""
    policy, model, value = (Net.from_case(case, name) for name in ("policy", "model", "value"))
    s0 = torch.tensor(case["s0"], dtype=torch.float64, requires_grad=True)
    out: dict[str, torch.Tensor] = {}

    # rollout, eqs. (2)-(5): every member starts at s0
    out.update(ucb_rollout(policy, model, value, s0, T=int(case["T"]), gamma=float(case["gamma"]),
                           beta=float(case["beta"]), eps_sigma=float(case["eps_sigma"])))
    ucb = out["ucb"]
    J = out["J"] = ucb.mean()
    grads = torch.autograd.grad(J, [*policy.parameters(), s0])
    out.update({f"dJ/policy/{key}": g for key, g in zip(policy.keys, grads)})
    out["dJ/s0"] = grads[-1]

    P = squash_penalty(policy, s0.detach(), float(case["squash_penalty"]))  # ours, not the paper's
    out["P"] = P
    grads = torch.autograd.grad(P, policy.parameters())
    out.update({f"dP/policy/{key}": g for key, g in zip(policy.keys, grads)})

    # value loss, eq. (6): the target ucb held fixed
    L_value = ((value(s0)[:, 0] - ucb.detach()) ** 2).mean()
    out["L_value"] = L_value
    grads = torch.autograd.grad(L_value, value.parameters())
    out.update({f"dL_value/value/{key}": g for key, g in zip(value.keys, grads)})

    # model loss, eq. (1): per-member batches, residual normalised by out_std
    bs, ba, bs_next, br = (torch.tensor(case[f"batch/{k}"], dtype=torch.float64) for k in ("s", "a", "s_next", "r"))
    tau = torch.cat([bs_next - bs, br[..., None]], dim=-1)
    e = (model(torch.cat([bs, ba], dim=-1)) - tau) / model.out_std
    L_model = (e**2).sum() / (e.shape[0] * e.shape[1])
    out["L_model"] = L_model
    grads = torch.autograd.grad(L_model, model.parameters())
    out.update({f"dL_model/model/{key}": g for key, g in zip(model.keys, grads)})

    # one Adam step, with torch's own optimiser in the state the case describes
    keys = [k[len("adam/param/"):] for k in case if k.startswith("adam/param/")]
    params = {k: torch.tensor(case[f"adam/param/{k}"], dtype=torch.float64, requires_grad=True) for k in keys}
    opt = torch.optim.Adam(
        list(params.values()), lr=float(case["adam/lr"]), betas=(float(case["adam/beta1"]),
        float(case["adam/beta2"])), eps=float(case["adam/eps"]), foreach=False,
    )
    for k, p in params.items():
        p.grad = torch.tensor(case[f"adam/grad/{k}"], dtype=torch.float64)
        opt.state[p] = {
            "step": torch.tensor(float(case["adam/step"])),
            "exp_avg": torch.tensor(case[f"adam/m/{k}"], dtype=torch.float64),
            "exp_avg_sq": torch.tensor(case[f"adam/v/{k}"], dtype=torch.float64),
        }
    opt.step()
    for k, p in params.items():
        out[f"adam/new_param/{k}"] = p
        out[f"adam/new_m/{k}"] = opt.state[p]["exp_avg"]
        out[f"adam/new_v/{k}"] = opt.state[p]["exp_avg_sq"]
    return {key: value.detach().numpy() for key, value in out.items()}


def _key_order(key: str) -> tuple[int, int, str]:
    """Sort keys as the contract lists them: by output pattern, then layer (W0, b0, W1, ...)."""
    for i, pattern in enumerate(oracle.OUTPUT_KEYS):
        prefix = pattern.removesuffix("{key}")
        if key == pattern:
            return i, 0, ""
        if pattern.endswith("{key}") and key.startswith(prefix):
            name = key[len(prefix):]
            return i, int(name[1:]), name[0]
    return len(oracle.OUTPUT_KEYS), 0, key


def main(argv: Sequence[str] | None = None) -> int:
    """Check CASES, and each golden file in argv (`python -m dove_ref.oracle golden DIR` writes them) against the
    outputs stored in it; print the table, return 1 if any key is off by more than RTOL."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("golden", nargs="*", type=Path,
                        help="golden files (.npz) to check against their stored outputs, besides the random cases")
    files = parser.parse_args(argv).golden
    checks = []  # (name, what it is, case, expected outputs)
    for kwargs in CASES:
        case = oracle.random_case(**kwargs)
        sizes = ", ".join(f"{k}={v}" for k, v in kwargs.items() if k != "seed")
        checks.append((f"case {kwargs['seed']}", sizes, case, oracle.evaluate(case)))
    for path in files:
        try:
            # as `python -m dove_ref.oracle check` reads it: no expected outputs, or an invalid case, is refused
            checks.append((path.stem, f"{path}, its stored outputs", *oracle_files.load_reference(path)))
        except ValueError as err:  # a usage error, before torch runs a case
            parser.error(f"{path} is not a golden file to check against ({str(err).removeprefix(f'{path}: ')})")
    table: dict[str, dict[str, float]] = {}
    failures = []
    for name, what, case, expected in checks:
        actual = torch_evaluate(case)
        for key, row in oracle.discrepancies(expected, actual).items():
            table.setdefault(key, {})[name] = row.max_rel
        try:
            oracle.compare(expected, actual, rtol=RTOL)
        except AssertionError as err:
            failures.append(f"{name} ({what}):\n{err}")
    names = [name for name, *_ in checks]
    for name, what, *_ in checks:
        print(f"{name}: {what}")
    print(f"\nlargest relative error per key (max |torch - numpy| / max |numpy|), torch {torch.__version__}\n")
    width = max(len(key) for key in table)
    print(f"{'key':<{width}}  " + "  ".join(f"{n:>12}" for n in names) + f"  {'max':>9}")
    for key, errors in sorted(table.items(), key=lambda item: _key_order(item[0])):
        cells = [f"{errors[n]:12.1e}" if n in errors else f"{'-':>12}" for n in names]
        print(f"{key:<{width}}  " + "  ".join(cells) + f"  {max(errors.values()):9.1e}")
    worst = max(max(errors.values()) for errors in table.values())
    if failures:
        print(f"\nFAIL (tolerance {RTOL:g}):\n\n" + "\n\n".join(failures))
        return 1
    print(f"\nOK: every key of {len(checks)} cases within {RTOL:g} (worst {worst:.1e})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
