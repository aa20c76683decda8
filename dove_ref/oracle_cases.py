"""Oracle cases: reading, checking and making them (the case half of `dove_ref.oracle`'s contract).

A case is a flat dict of float64 arrays; CASE_KEYS in `dove_ref.oracle` lists every key with its shape.
`check_case` validates a hand-made case, `random_case` makes a reproducible one of any size, and
`net_params` / `adam_keys` read its networks and its Adam state. `dove_ref.oracle` re-exports them all.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from dove_ref.mlp import ACTIVATIONS, Params, init_mlp, n_layers, trainable_keys

Case = dict[str, np.ndarray]

NETS = ("policy", "model", "value")
"""The networks of a case, each stored under `{net}/...` as an mlp record."""

_SCALARS = ("gamma", "beta", "eps_sigma", "squash_penalty", "adam/lr", "adam/beta1", "adam/beta2", "adam/eps")
_INTEGERS = ("T", "adam/step")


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


def check_case(case: Mapping[str, np.ndarray]) -> None:
    """Raise ValueError listing every missing key, wrong shape or dtype of `case` (see oracle.CASE_KEYS)."""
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
