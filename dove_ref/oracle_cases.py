"""Oracle cases: reading and checking them (the case half of `dove_ref.oracle`'s contract).

A case is a flat dict of float64 arrays; CASE_KEYS in `dove_ref.oracle` lists every key with its shape.
`check_case` validates a hand-made case, and `net_params` / `adam_keys` read its networks and its Adam
state (`dove_ref.oracle_random.random_case` makes one). `dove_ref.oracle` re-exports them all.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from dove_ref.mlp import ACTIVATIONS, Params, layer_number

Case = dict[str, np.ndarray]

NETS = ("policy", "model", "value")
"""The networks of a case, each stored under `{net}/...` as an mlp record."""

_SCALARS = ("gamma", "beta", "eps_sigma", "squash_penalty", "adam/lr", "adam/beta1", "adam/beta2", "adam/eps")
_INTEGERS = ("T", "adam/step")
_BATCH = ("batch/s", "batch/a", "batch/s_next", "batch/r")
_NORMALISERS = ("in_mean", "in_std", "out_mean", "out_std")
_ACTIVATION_KEYS = ("hidden_activation", "output_activation")
_ADAM_PARTS = ("param", "grad", "m", "v")
_BOUNDS: dict[str, tuple[int, bool, int | None]] = {
    "T": (1, False, None), "adam/step": (0, False, None), "gamma": (0, False, 1), "beta": (0, False, None),
    "eps_sigma": (0, True, None), "squash_penalty": (0, False, None), "adam/lr": (0, True, None),
    "adam/beta1": (0, False, 1), "adam/beta2": (0, False, 1), "adam/eps": (0, True, None),
}
"""Documented ranges (CASE_KEYS) of single keys, exactly those `evaluate`'s functions require (rollout.py,
adam.py): key -> (low, strict, high), value > low if strict else >= low, and value < high unless high is None
(finiteness is checked first); in_std, out_std and adam/v/* below."""


# --- reading a case ------------------------------------------------------------------------------------
def net_params(case: Mapping[str, np.ndarray], net: str) -> Params:
    """The mlp record of `net` ('policy', 'model' or 'value'): the case's `{net}/...` keys, unprefixed."""
    prefix = f"{net}/"
    return {key[len(prefix):]: value for key, value in case.items() if key.startswith(prefix)}


def _layer_order(name: str) -> tuple[int, int, bool, str]:
    # W0, b0, W1, b1, ... in layer order; any other name after them, alphabetically
    i = layer_number(name)
    return (1, 0, False, name) if i is None else (0, i, name[0] == "b", "")


def adam_keys(case: Mapping[str, np.ndarray]) -> list[str]:
    """The parameter keys of the case's Adam state, in trainable order (W0, b0, W1, ...)."""
    return sorted((key[len("adam/param/"):] for key in case if key.startswith("adam/param/")), key=_layer_order)


# --- checking a case -----------------------------------------------------------------------------------
def _layers(params: Params) -> int:
    # layers 0..k-1 from every W{i} and b{i}, so a missing W or b of any layer is named, not a shorter network
    return 1 + max((i for i in map(layer_number, params) if i is not None), default=0)


def _kind(key: str) -> str | None:
    # the dtype CASE_KEYS documents for key: 'int', 'str' or 'float'; None for a key outside the contract
    if key in _INTEGERS:
        return "int"
    head, _, name = key.partition("/")
    if head in NETS and name in _ACTIVATION_KEYS:
        return "str"
    if (key in (*_SCALARS, "s0", *_BATCH) or (head in NETS and (name in _NORMALISERS or _layer_order(name)[0] == 0))
            or (head == "adam" and name.partition("/")[0] in _ADAM_PARTS and "/" in name)):
        return "float"
    return None


def _missing(case: Mapping[str, np.ndarray]) -> list[str]:
    want = [*_SCALARS, *_INTEGERS, "s0", *_BATCH]
    for net in NETS:
        layers = [f"{net}/{p}{i}" for i in range(_layers(net_params(case, net))) for p in "Wb"]
        want += [*layers, *(f"{net}/{key}" for key in (*_NORMALISERS, *_ACTIVATION_KEYS))]
    names = sorted({key.split("/", 2)[2] for key in case if key.count("/") >= 2 and key.split("/")[0] == "adam"
                    and key.split("/")[1] in _ADAM_PARTS}, key=_layer_order)
    want += [f"adam/{part}/{name}" for name in names for part in _ADAM_PARTS]
    missing = [f"missing key {key!r}" for key in want if key not in case]
    if not names:
        missing.append("missing keys 'adam/param/{key}', ...: the Adam state needs at least one parameter")
    return missing


def _value_problem(key: str, kind: str | None, value: np.ndarray) -> str | None:
    # one message per key: its dtype (and a scalar's shape), else non-finite entries, else its documented range
    scalar = key in _SCALARS or key in _INTEGERS
    if kind == "str":
        return None  # checked with the network's activations
    if kind is None:
        bad = value.dtype.kind == "f" and value.dtype != np.float64
    elif kind == "int":
        bad = not np.issubdtype(value.dtype, np.integer)
    else:
        bad = value.dtype != np.float64
    if scalar and (bad or value.shape != ()):
        want = "integer" if kind == "int" else "float64"
        return f"{key}: expected a 0-d {want} array, got shape {value.shape} {value.dtype}"
    if bad:
        return f"{key}: expected float64, got {value.dtype}"
    if kind is None or value.size == 0:
        return None
    if not np.all(np.isfinite(value)):
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(value))[0])
        return f"{key}: expected finite values, got {value[index]}" + (f" at index {index}" if index else "")
    head, _, name = key.partition("/")
    if key in _BOUNDS:
        bound, strict, high = _BOUNDS[key]
    elif (head in NETS and name in ("in_std", "out_std")) or key.startswith("adam/v/"):
        bound, strict, high = 0, head != "adam", None  # in_std, out_std > 0; adam/v >= 0
    else:
        return None
    lowest, highest = (tuple(int(i) for i in np.unravel_index(int(arg(value)), value.shape))
                       for arg in (np.argmin, np.argmax))
    if value[lowest] < bound or (value[lowest] == bound and strict):
        index = lowest
    elif high is not None and value[highest] >= high:
        index = highest
    else:
        return None
    what = ("an integer" if kind == "int" else "a value") if scalar else "every entry"
    want = f"{'>' if strict else '>='} {bound}" if high is None else f"in {'(' if strict else '['}{bound}, {high})"
    where = f" at index {index}" if index else ""
    return f"{key}: expected {what} {want}, got {value[index].item()!r}{where}"


def _fits(shape: tuple[int, ...], want: tuple[int | None, ...]) -> bool:
    # None in want is a size that could not be read off a missing or misshapen key: it matches anything
    return len(shape) == len(want) and all(w is None or s == w for s, w in zip(shape, want))


def _show(want: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("?" if w is None else str(w) for w in want) + ("," if len(want) == 1 else "") + ")"


def check_case(case: Mapping[str, np.ndarray]) -> None:
    """Raise ValueError naming every missing key, then every wrong dtype, non-finite entry, value out of its
    documented range (CASE_KEYS) and wrong shape of `case`. Keys outside CASE_KEYS are ignored (but a float
    one must be float64)."""
    if not isinstance(case, Mapping):
        raise ValueError(f"case: expected a mapping of key -> array (a dict, or an np.load of an .npz), got "
                         f"{type(case).__name__}")
    problems = _missing(case)
    for key in case:  # a typo of a layer key (W01, W²), which mlp would not count as a layer, is named
        head, _, name = key.partition("/")
        if head in NETS and name[:1] in ("W", "b") and name[1:].isdigit() and layer_number(name) is None:
            problems.append(f"{key}: not a layer key; expected {name[0]}0, {name[0]}1, ... (ASCII digits, no leading "
                            "zero)")
    for key, value in case.items():
        problem = _value_problem(key, _kind(key), np.asarray(value))
        if problem is not None:
            problems.append(problem)

    s0 = np.asarray(case["s0"]) if "s0" in case else None
    if s0 is not None and (s0.ndim != 2 or s0.shape[0] < 1):
        problems.append(f"s0: expected shape (B, n) with B >= 1, got {s0.shape}")
    n = s0.shape[1] if s0 is not None and s0.ndim == 2 else None
    policy, model = net_params(case, "policy"), net_params(case, "model")
    W_last = policy.get(f"W{_layers(policy) - 1}")
    m = np.shape(W_last)[-1] if W_last is not None and np.ndim(W_last) == 2 else None
    M = np.shape(model["W0"])[0] if np.ndim(model.get("W0")) == 3 else None
    model_in, model_out = None if n is None or m is None else n + m, None if n is None else n + 1
    # n, m, M are read off s0, the policy's last W, the model's W0: say so, as one wrong key shows everywhere
    n_from, m_from = "n from s0", f"m from policy/W{_layers(policy) - 1}"
    dims = {"policy": (n, m, None, (n_from, "m")), "value": (n, 1, None, (n_from, "V is scalar")),
            "model": (model_in, model_out, M, (f"n + m, {n_from}, {m_from}", f"n + 1, {n_from}"))}
    for net, (d_in, d_out, members, sources) in dims.items():
        problems += _check_net(net_params(case, net), net, d_in, d_out, members, sources)

    b = np.shape(case["batch/s"])[1] if np.ndim(case.get("batch/s")) == 3 else None
    if b == 0:  # L_model, a mean over no transitions, would be NaN
        problems.append(f"batch/s: expected shape (M, b, n) with b >= 1, got {np.shape(case['batch/s'])}")
    for key, tail, names in (("batch/s", (n,), "M, b, n"), ("batch/a", (m,), "M, b, m"),
                             ("batch/s_next", (n,), "M, b, n"), ("batch/r", (), "M, b")):
        if key in case and not _fits(np.shape(case[key]), (M, b, *tail)):
            problems.append(f"{key}: expected shape ({names}) = {_show((M, b, *tail))}, got {np.shape(case[key])}")

    for name in adam_keys(case):
        shape = np.shape(case[f"adam/param/{name}"])
        for key in (f"adam/{part}/{name}" for part in ("grad", "m", "v")):
            if key in case and np.shape(case[key]) != shape:
                problems.append(f"{key}: expected shape {shape} (of adam/param/{name}), got {np.shape(case[key])}")
    if problems:
        raise ValueError("invalid oracle case:\n  " + "\n  ".join(problems))


def _check_net(params: Params, net: str, d_in: int | None, d_out: int | None, members: int | None,
               sources: tuple[str, str]) -> list[str]:
    # shapes only: missing keys are named by _missing, and sizes of None (unknown) are not checked
    problems: list[str] = []
    k = _layers(params)
    lead = () if net != "model" else (members,)
    for i in range(k):
        if f"W{i}" not in params:
            continue
        W = np.asarray(params[f"W{i}"])
        if W.ndim != len(lead) + 2 or not _fits(W.shape[:len(lead)], lead):
            what = "(M, d_in, d_out)" if lead else "(d_in, d_out)"
            problems.append(f"{net}/W{i}: expected shape {what}, got {W.shape}")
            continue
        want_b = (*lead, 1, W.shape[-1]) if lead else (W.shape[-1],)
        if f"b{i}" in params and not _fits(np.shape(params[f"b{i}"]), want_b):
            problems.append(f"{net}/b{i}: expected shape {_show(want_b)}, got {np.shape(params[f'b{i}'])}")
        previous = params.get(f"W{i - 1}")
        if previous is not None and np.ndim(previous) == W.ndim and np.shape(previous)[-1] != W.shape[-2]:
            problems.append(f"{net}/W{i}: input size {W.shape[-2]} != output size of {net}/W{i - 1}")
    first, last = params.get("W0"), params.get(f"W{k - 1}")
    if first is not None and d_in is not None and np.shape(first)[-2:-1] != (d_in,):
        transposed = np.shape(first)[-1] == d_in  # as torch's nn.Linear stores it
        layout = "; W is (d_in, d_out), applied as h @ W (torch's nn.Linear.weight is W.T)" if transposed else ""
        problems.append(f"{net}/W0: expected input size {d_in} ({sources[0]}), got shape {np.shape(first)}{layout}")
    if last is not None and d_out is not None and np.shape(last)[-1:] != (d_out,):
        problems.append(f"{net}/W{k - 1}: expected output size {d_out} ({sources[1]}), got shape {np.shape(last)}")
    for key, W, axis, size in (("in_mean", first, -2, d_in), ("in_std", first, -2, d_in),
                               ("out_mean", last, -1, d_out), ("out_std", last, -1, d_out)):
        own = np.shape(W)[axis] if np.ndim(W) >= 2 else None
        want = own if size is None else size
        # own not in (None, want): W's size is wrong and named above, and the normaliser is not blamed for it
        if key in params and want is not None and own in (None, want) and np.shape(params[key]) != (want,):
            problems.append(f"{net}/{key}: expected shape {(want,)}, got {np.shape(params[key])}")
    for key in _ACTIVATION_KEYS:
        if key in params and (np.shape(params[key]) != () or str(params[key]) not in ACTIVATIONS):
            problems.append(f"{net}/{key}: expected a 0-d string in {sorted(ACTIVATIONS)}, got {params[key]!r}")
    return problems
