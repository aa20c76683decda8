"""Random oracle cases: `random_case` makes a reproducible case of any size (`dove_ref.oracle` re-exports it).

Every array is drawn from one `np.random.default_rng(seed)` stream in a fixed order, so a seed and sizes name
a case: the golden files (`dove_ref.oracle.GOLDEN_CASES`) are such cases. The draws are chosen so that a
mistake shows: non-trivial normalisers, non-zero biases, model outputs small enough that T-step rollouts stay
in range, and an Adam state with random moments and step >= 1.
"""

from __future__ import annotations

import numpy as np

from dove_ref.checks import is_int, is_real
from dove_ref.mlp import Params, init_mlp, trainable_keys
from dove_ref.oracle_cases import Case, check_case

__all__ = ["random_case"]


def random_case(
    seed: int, *, n: int = 3, m: int = 2, M: int = 3, B: int = 4, T: int = 3, hidden: tuple[int, ...] = (8,),
    activation: str = "tanh", batch: int = 5,
    policy_hidden: tuple[int, ...] | None = None, model_hidden: tuple[int, ...] | None = None,
    value_hidden: tuple[int, ...] | None = None, policy_activation: str | None = None,
    model_activation: str | None = None, value_activation: str | None = None,
    gamma: float | None = None, beta: float | None = None, eps_sigma: float | None = None,
    squash_penalty: float | None = None,
) -> Case:
    """A reproducible random case: n state dims, m action dims, M members, B initial states, horizon T.

    `hidden` and `activation` apply to all three networks unless overridden per network; `batch` is the
    per-member size b of the model-learning batch. Every normaliser has non-trivial means and stds and
    every bias is non-zero, so a forgotten normalisation or bias shows. gamma, beta, eps_sigma and
    squash_penalty are drawn from the seed's stream unless given; giving one changes no other key. The
    policy's output is tanh-scaled (out_mean, out_std: centre and half-range of an action box), model and
    value outputs are identity. The Adam state is on the policy's keys: parameters = the policy's, with
    random gradient, moments and step >= 1.
    """
    for name, value, low in (("seed", seed, 0), ("n", n, 1), ("m", m, 1), ("M", M, 1), ("B", B, 1), ("T", T, 1),
                             ("batch", batch, 1)):
        if not is_int(value) or value < low:
            raise ValueError(f"random_case: expected {name} to be an integer >= {low}, got {value!r}")
    for name, widths in (("hidden", hidden), ("policy_hidden", policy_hidden), ("model_hidden", model_hidden),
                         ("value_hidden", value_hidden)):
        if widths is not None and not (isinstance(widths, tuple) and all(is_int(w) and w >= 1 for w in widths)):
            raise ValueError(f"random_case: expected {name} to be a tuple of integers >= 1, got {widths!r}")
    for name, given in (("gamma", gamma), ("beta", beta), ("eps_sigma", eps_sigma), ("squash_penalty", squash_penalty)):
        if given is not None and not is_real(given):  # a string or a bool would be cast without a word
            raise ValueError(f"random_case: expected {name} to be a number or None, got {given!r}")
    rng = np.random.default_rng(seed)

    def network(sizes: tuple[int, ...], act: str, out_act: str, members: int | None,
                out_mean_scale: float, out_std_range: tuple[float, float]) -> Params:
        d_in, d_out = sizes[0], sizes[-1]
        params = init_mlp(rng, sizes, hidden_activation=act, output_activation=out_act, members=members,
                          in_mean=rng.normal(0.0, 1.0, d_in), in_std=rng.uniform(0.5, 2.0, d_in),
                          out_mean=rng.normal(0.0, out_mean_scale, d_out), out_std=rng.uniform(*out_std_range, d_out))
        for i in range(len(sizes) - 1):  # init_mlp's biases are 0: make them show
            params[f"b{i}"] = rng.normal(0.0, 0.3, params[f"b{i}"].shape)
        return params

    def pick(override, default):
        return default if override is None else override

    def scalar(given: float | None, drawn: float) -> np.ndarray:  # drawn even if given: the other draws stay
        return np.array(drawn if given is None else given, dtype=np.float64)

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
    case["gamma"] = scalar(gamma, rng.uniform(0.8, 0.99))
    case["beta"] = scalar(beta, rng.uniform(0.5, 2.5))
    case["eps_sigma"] = scalar(eps_sigma, 10.0 ** rng.uniform(-3, -1))
    case["batch/s"] = s = rng.normal(0.0, 1.0, (M, batch, n))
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
    case["squash_penalty"] = scalar(squash_penalty, rng.uniform(0.01, 1.0))
    check_case(case)
    return case
