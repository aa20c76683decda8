"""The oracle contract: cases, evaluate's keys and gradients, compare's messages, files, CLI, golden cases."""

from __future__ import annotations

import io
import re
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dove_ref import oracle
from dove_ref.mlp import ACTIVATIONS, forward, n_layers, trainable_keys
from dove_ref.rollout import ucb_rollout
from tests.builders import load_example
from tests.gradcheck import assert_grad_close, numerical_param_vjp

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden"

GOLDEN_RTOL = 1e-13
"""Accepted relative error against a golden file when the bits differ (another BLAS or summation order)."""


def small_case(seed: int = 0, **kwargs) -> oracle.Case:
    sizes = {"n": 3, "m": 2, "M": 3, "B": 4, "T": 2, "hidden": (5,), "activation": "tanh", "batch": 3}
    return oracle.random_case(seed, **{**sizes, **kwargs})


# --- random_case ----------------------------------------------------------------------------------------
def test_random_case_is_reproducible_and_seed_dependent():
    a, b, c = small_case(7), small_case(7), small_case(8)
    assert list(a) == list(b)
    assert all(np.array_equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in a)
    assert not np.array_equal(a["policy/W0"], c["policy/W0"])


def test_random_case_has_nontrivial_normalisers_and_biases():
    case = small_case(3)
    for net in oracle.NETS:
        assert np.all(np.abs(case[f"{net}/in_mean"]) > 0) and np.all(case[f"{net}/in_std"] != 1.0)
        assert np.all(case[f"{net}/out_mean"] != 0) and np.all(case[f"{net}/out_std"] != 1.0)
        assert all(np.all(case[f"{net}/{k}"] != 0) for k in trainable_keys(oracle.net_params(case, net)))
    assert str(case["policy/output_activation"]) == "tanh"
    assert str(case["model/output_activation"]) == str(case["value/output_activation"]) == "identity"
    assert int(case["adam/step"]) >= 1
    assert case["T"].dtype == np.int64 and case["adam/step"].dtype == np.int64
    assert case["policy/hidden_activation"].shape == () and case["policy/hidden_activation"].dtype.kind == "U"


def test_random_case_key_layout():
    case = small_case(0, n=3, m=2, M=4, B=5, T=2, hidden=(6, 7), batch=3)
    assert case["policy/W0"].shape == (3, 6) and case["policy/b0"].shape == (6,)
    assert case["policy/W2"].shape == (7, 2)
    assert case["model/W0"].shape == (4, 5, 6) and case["model/b0"].shape == (4, 1, 6)
    assert case["model/W2"].shape == (4, 7, 4) and case["model/out_std"].shape == (4,)
    assert case["value/W2"].shape == (7, 1) and case["value/in_mean"].shape == (3,)
    assert case["s0"].shape == (5, 3)
    assert case["batch/s"].shape == (4, 3, 3) and case["batch/a"].shape == (4, 3, 2)
    assert case["batch/s_next"].shape == (4, 3, 3) and case["batch/r"].shape == (4, 3)
    assert oracle.adam_keys(case) == trainable_keys(oracle.net_params(case, "policy"))
    assert all(case[f"adam/param/{k}"].shape == case[f"policy/{k}"].shape for k in oracle.adam_keys(case))


def test_random_case_overrides_per_network():
    case = small_case(1, activation="softplus", model_activation="swish", value_hidden=(2,), gamma=0.5)
    assert str(case["policy/hidden_activation"]) == "softplus"
    assert str(case["model/hidden_activation"]) == "swish"
    assert case["value/W0"].shape == (3, 2) and "value/W2" not in case
    assert float(case["gamma"]) == 0.5


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda c: c.pop("gamma"), "missing key 'gamma'"),
        (lambda c: c.update({"s0": c["s0"].astype(np.float32)}), "s0: expected float64"),
        (lambda c: c.update({"model/b0": c["model/b0"][:, 0]}), "model/b0: expected shape (3, 1, 5)"),
        (lambda c: c.update({"policy/W0": c["policy/W0"].T.copy()}), "policy/W0: expected input size"),
        (lambda c: c.update({"batch/r": c["batch/r"][:, :-1]}), "batch/r: expected shape (M, b)"),
        (lambda c: c.update({"batch/r": c["batch/r"][..., None]}),
         "batch/r: expected shape (M, b) = (3, 3), got (3, 3, 1)"),
        (lambda c: c.update({"T": np.array(0)}), "T: expected an integer >= 1"),
        (lambda c: c.update({"value/hidden_activation": np.array("gelu")}),
         "value/hidden_activation: expected a 0-d string in ['identity', 'relu', 'softplus', 'swish', 'tanh']"),
        (lambda c: c.pop("adam/v/W0"), "missing key 'adam/v/W0'"),
        (lambda c: c.update({"gamma": np.array(1.0)}), "gamma: expected a value in [0, 1), got 1.0"),
        (lambda c: c.update({"beta": np.array(-1.0)}), "beta: expected a value >= 0, got -1.0"),
        (lambda c: c.update({"adam/lr": np.array(0.0)}), "adam/lr: expected a value > 0, got 0.0"),
        (lambda c: c.update({"adam/beta2": np.array(1.0)}), "adam/beta2: expected a value in [0, 1), got 1.0"),
    ],
)
def test_check_case_names_the_problem(mutate, message):
    case = small_case(0)
    mutate(case)
    with pytest.raises(ValueError, match="invalid oracle case") as info:
        oracle.evaluate(case)
    assert message in str(info.value)


@pytest.mark.parametrize(("name", "value"), [("gamma", 1.0), ("gamma", -0.5), ("beta", -1.0)])
def test_random_case_refuses_a_scalar_outside_its_range(name, value):
    with pytest.raises(ValueError, match=re.escape(f"invalid oracle case:\n  {name}: expected a value")):
        small_case(0, **{name: value})


@pytest.mark.parametrize(("name", "value"), [("gamma", 0.5), ("beta", 1.0), ("eps_sigma", 0.01),
                                             ("squash_penalty", 0.0)])
def test_random_case_fixing_one_scalar_changes_no_other_key(name, value):
    base, fixed = small_case(5), small_case(5, **{name: value})
    assert float(fixed[name]) == value and fixed[name].dtype == np.float64
    assert [k for k in base if not np.array_equal(base[k], fixed[k])] == [name]
    assert "fixing one changes no other key of the case" in _flat_doc()


def _problems(case: oracle.Case) -> list[str]:
    """check_case's problem lines for `case` ([] if it is valid)."""
    try:
        oracle.check_case(case)
    except ValueError as err:
        return str(err).splitlines()[1:]
    return []


def test_check_case_names_exactly_the_missing_key():
    """Drop any one key: the only problem is that key, no shape errors that come from its absence."""
    case = small_case(0)
    for key in case:
        assert _problems({k: v for k, v in case.items() if k != key}) == [f"  missing key {key!r}"], key


def _layer_or_adam(key: str) -> bool:
    # keys whose absence can hide that they were ever there (a net's last layer, a whole adam/* group)
    name = key.split("/")[-1]
    layer = name[:1] in ("W", "b") and name[1:].isdigit() and name[1:] != "0"
    return layer or (key.startswith("adam/") and key.count("/") == 2)


@given(data=st.data())
def test_check_case_names_every_missing_key_first_and_nothing_else(data):
    case = small_case(data.draw(st.integers(0, 3)), hidden=(4, 3))
    pool = [k for k in case if not _layer_or_adam(k)]
    dropped = data.draw(st.lists(st.sampled_from(pool), min_size=1, unique=True))
    problems = _problems({k: v for k, v in case.items() if k not in dropped})
    assert sorted(problems) == sorted(f"  missing key {k!r}" for k in dropped)


def test_check_case_names_a_dropped_last_layer_and_adam_group():
    case = small_case(0)  # policy W0, b0, W1, b1
    assert _problems({k: v for k, v in case.items() if k != "policy/W1"}) == ["  missing key 'policy/W1'"]
    no_params = {k: v for k, v in case.items() if not k.startswith("adam/param/")}
    assert _problems(no_params) == [f"  missing key 'adam/param/{k}'" for k in ("W0", "b0", "W1", "b1")]
    no_adam = {k: v for k, v in case.items() if not k.startswith(("adam/param/", "adam/grad/", "adam/m/", "adam/v/"))}
    assert len(_problems(no_adam)) == 1 and "at least one parameter" in _problems(no_adam)[0]
    missing_first = {**case, "gamma": np.array([0.9])}
    del missing_first["s0"]
    gamma = "  gamma: expected a 0-d float64 array, got shape (1,) float64"
    assert _problems(missing_first) == ["  missing key 's0'", gamma]  # missing keys first


@pytest.mark.parametrize("key", ["s0", "gamma", "beta", "policy/W0", "model/b1", "value/in_mean", "batch/r",
                                 "adam/grad/W0", "adam/lr", "squash_penalty"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_check_case_rejects_non_finite_inputs(key, bad):
    case = small_case(0)
    value = case[key].copy()
    value[(0,) * value.ndim] = bad
    case[key] = value
    assert _problems(case) == [f"  {key}: expected finite values, got {bad}" + (" at index " + str((0,) * value.ndim)
                                                                                  if value.ndim else "")]


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("eps_sigma", 0.0, "eps_sigma: expected a value > 0, got 0.0"),
        ("eps_sigma", -1.0, "eps_sigma: expected a value > 0, got -1.0"),
        ("squash_penalty", -0.5, "squash_penalty: expected a value >= 0, got -0.5"),
        ("T", 0, "T: expected an integer >= 1, got 0"),
        ("adam/step", -1, "adam/step: expected an integer >= 0, got -1"),
        ("adam/step", 2.0, "adam/step: expected a 0-d integer array, got shape () float64"),
        ("policy/in_std", np.array([1.0, 0.0, 2.0]), "policy/in_std: expected every entry > 0, got 0.0 at index (1,)"),
        ("model/out_std", -np.ones(4), "model/out_std: expected every entry > 0, got -1.0 at index (0,)"),
        ("value/out_std", np.zeros(1), "value/out_std: expected every entry > 0, got 0.0 at index (0,)"),
        ("value/in_std", np.array([1.0, 1.0, -3.0]), "value/in_std: expected every entry > 0, got -3.0 at index (2,)"),
        ("adam/v/b0", -np.ones(5), "adam/v/b0: expected every entry >= 0, got -1.0 at index (0,)"),
        ("gamma", 1.0, "gamma: expected a value in [0, 1), got 1.0"),
        ("gamma", -0.1, "gamma: expected a value in [0, 1), got -0.1"),
        ("beta", -1.0, "beta: expected a value >= 0, got -1.0"),
        ("adam/lr", 0.0, "adam/lr: expected a value > 0, got 0.0"),
        ("adam/lr", -1e-3, "adam/lr: expected a value > 0, got -0.001"),
        ("adam/beta1", 1.0, "adam/beta1: expected a value in [0, 1), got 1.0"),
        ("adam/beta1", -0.5, "adam/beta1: expected a value in [0, 1), got -0.5"),
        ("adam/beta2", 1.5, "adam/beta2: expected a value in [0, 1), got 1.5"),
        ("adam/eps", 0.0, "adam/eps: expected a value > 0, got 0.0"),
        ("adam/eps", -1e-8, "adam/eps: expected a value > 0, got -1e-08"),
    ],
)
def test_check_case_enforces_the_documented_ranges(key, value, message):
    case = small_case(0)
    case[key] = np.asarray(value)
    assert _problems(case) == [f"  {message}"]


def test_check_case_accepts_the_ranges_boundaries():
    case = small_case(0)
    case.update({"adam/step": np.array(0), "squash_penalty": np.array(0.0), "adam/v/W0": np.zeros((3, 5)),
                 "gamma": np.array(0.0), "beta": np.array(0.0), "adam/beta1": np.array(0.0),
                 "adam/beta2": np.array(0.0)})
    outputs = oracle.evaluate(case)
    assert [key for key, x in outputs.items() if not np.all(np.isfinite(x))] == []
    assert outputs["P"] == 0.0 and all(np.all(outputs[k] == 0.0) for k in outputs if k.startswith("dP/"))


def _documented_range(key: str) -> tuple[float, bool, float]:
    """(low, strict, high) from a scalar's CASE_KEYS meaning (', > 0', ', >= 0' or ', in [0, 1)'); high is open."""
    meaning = oracle.CASE_KEYS[key][1]
    found = re.search(r", (>=|>) (\d+)( \(.*\))?$|, in \[(\d+), (\d+)\)$", meaning)
    assert found, f"CASE_KEYS documents no range for {key!r}: {meaning!r}"
    op, low, _, closed_low, high = found.groups()
    return (float(low), op == ">", np.inf) if op else (float(closed_low), False, float(high))


def test_every_scalar_documents_the_range_check_case_enforces():
    """Inside the range CASE_KEYS gives, evaluate runs; just outside, check_case names the key (evaluate's
    functions never see it)."""
    for key in ("gamma", "beta", "eps_sigma", "squash_penalty", "adam/lr", "adam/beta1", "adam/beta2", "adam/eps"):
        low, strict, high = _documented_range(key)
        inside = [np.nextafter(low, np.inf) if strict else low]
        outside = [low if strict else np.nextafter(low, -np.inf), low - 1.0]
        if high < np.inf:
            inside, outside = [*inside, np.nextafter(high, -np.inf)], [*outside, high, high + 1.0]
        for value in inside:
            oracle.evaluate({**small_case(0), key: np.array(value)})
        want = f"in [{low:g}, {high:g})" if high < np.inf else f"{'>' if strict else '>='} {low:g}"
        for value in outside:
            problems = _problems({**small_case(0), key: np.array(value)})
            assert problems == [f"  {key}: expected a value {want}, got {float(value)!r}"], (key, value)


@pytest.mark.parametrize(
    ("key", "convert", "message"),
    [
        ("policy/W0", lambda v: np.round(v * 3).astype(np.int64), "policy/W0: expected float64, got int64"),
        ("s0", lambda v: v.astype(np.complex128), "s0: expected float64, got complex128"),
        ("batch/r", lambda v: v > 0, "batch/r: expected float64, got bool"),
        ("adam/m/W0", lambda v: v.astype(np.float32), "adam/m/W0: expected float64, got float32"),
        ("squash_penalty", lambda v: np.array("x"), "squash_penalty: expected a 0-d float64 array, got shape () <U1"),
        ("gamma", lambda v: v.astype(np.float32), "gamma: expected a 0-d float64 array, got shape () float32"),
        ("beta", lambda v: np.array(1), "beta: expected a 0-d float64 array, got shape () int64"),
        ("T", lambda v: np.array("3"), "T: expected a 0-d integer array, got shape () <U1"),
    ],
)
def test_check_case_rejects_other_dtypes_once(key, convert, message):
    case = small_case(0)
    case[key] = convert(case[key])
    assert _problems(case) == [f"  {message}"]
    with pytest.raises(ValueError, match="invalid oracle case"):
        oracle.evaluate(case)


# --- evaluate -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sizes", [{"M": 1, "T": 1, "B": 1}, {"M": 4, "T": 3, "B": 2, "hidden": (3, 4)}])
def test_evaluate_keys_shapes_dtypes(sizes):
    case = small_case(2, **sizes)
    out = oracle.evaluate(case)
    assert list(out) == oracle.output_keys(case)
    M, B, n = sizes["M"], sizes["B"], 3
    assert out["eta"].shape == (M, B)  # ensemble axis first
    assert out["mu"].shape == out["sigma"].shape == out["ucb"].shape == (B,)
    assert out["J"].shape == out["L_value"].shape == out["L_model"].shape == ()
    assert out["dJ/s0"].shape == (B, n)
    for net, prefix in (("policy", "dJ/policy/"), ("value", "dL_value/value/"), ("model", "dL_model/model/")):
        for key in trainable_keys(oracle.net_params(case, net)):
            assert out[prefix + key].shape == case[f"{net}/{key}"].shape
    for key in oracle.adam_keys(case):
        for part in ("new_param", "new_m", "new_v"):
            assert out[f"adam/{part}/{key}"].shape == case[f"adam/param/{key}"].shape
    assert all(v.dtype == np.float64 and np.all(np.isfinite(v)) for v in out.values())


def test_evaluate_follows_the_documented_formulas():
    """Eqs. (4)-(6) and Adam, written out here from the README, on evaluate's own eta."""
    case = small_case(5, M=4, B=3)
    out = oracle.evaluate(case)
    eta, beta, eps_sigma = out["eta"], float(case["beta"]), float(case["eps_sigma"])
    np.testing.assert_allclose(out["mu"], eta.mean(axis=0), rtol=1e-15)
    np.testing.assert_allclose(out["sigma"], np.sqrt(((eta - eta.mean(0)) ** 2).mean(0) + eps_sigma), rtol=1e-14)
    np.testing.assert_allclose(out["ucb"], out["mu"] + beta * out["sigma"], rtol=1e-15)
    np.testing.assert_allclose(out["J"], out["ucb"].mean(), rtol=1e-15)
    V = forward(oracle.net_params(case, "value"), case["s0"])[0][:, 0]
    np.testing.assert_allclose(out["L_value"], np.mean((V - out["ucb"]) ** 2), rtol=1e-14)
    t = int(case["adam/step"]) + 1
    lr, b1, b2, eps = (float(case[f"adam/{k}"]) for k in ("lr", "beta1", "beta2", "eps"))
    for key in oracle.adam_keys(case):
        g, m, v = (case[f"adam/{p}/{key}"] for p in ("grad", "m", "v"))
        m1, v1 = b1 * m + (1 - b1) * g, b2 * v + (1 - b2) * g * g
        p1 = case[f"adam/param/{key}"] - lr * (m1 / (1 - b1**t)) / (np.sqrt(v1 / (1 - b2**t)) + eps)
        np.testing.assert_allclose(out[f"adam/new_m/{key}"], m1, rtol=1e-14)
        np.testing.assert_allclose(out[f"adam/new_v/{key}"], v1, rtol=1e-14)
        np.testing.assert_allclose(out[f"adam/new_param/{key}"], p1, rtol=1e-14)


def test_evaluate_single_member_has_sigma_sqrt_eps():
    case = small_case(4, M=1)
    out = oracle.evaluate(case)
    np.testing.assert_array_equal(out["sigma"], np.full(4, np.sqrt(float(case["eps_sigma"]))))


def test_evaluate_does_not_modify_the_case():
    case = small_case(6)
    before = {k: v.copy() for k, v in case.items()}
    oracle.evaluate(case)
    assert all(np.array_equal(case[k], before[k]) for k in before)


# --- finite differences for every gradient key ------------------------------------------------------------
@st.composite
def cases(draw):
    acts = st.sampled_from(["tanh", "swish", "softplus"])
    return oracle.random_case(
        draw(st.integers(0, 2**31 - 1)),
        n=draw(st.integers(1, 3)), m=draw(st.integers(1, 2)), M=draw(st.integers(1, 3)),
        B=draw(st.integers(1, 3)), T=draw(st.integers(1, 3)), batch=draw(st.integers(1, 3)),
        hidden=tuple(draw(st.lists(st.integers(1, 4), min_size=1, max_size=2))),
        activation=draw(acts), model_activation=draw(acts), value_activation=draw(acts),
    )


def J_of(case: oracle.Case) -> float:
    """J = mean(ucb) of the case's rollout (forward only)."""
    kw = {"T": int(case["T"]), "gamma": float(case["gamma"]), "beta": float(case["beta"]),
          "eps_sigma": float(case["eps_sigma"])}
    nets = [oracle.net_params(case, net) for net in oracle.NETS]
    return ucb_rollout(*nets, case["s0"], **kw)[0].J


def L_model_of(case: oracle.Case) -> float:
    """Eq. (1) as the README writes it (forward only)."""
    model = oracle.net_params(case, "model")
    s, a, s_next, r = (case[f"batch/{k}"] for k in ("s", "a", "s_next", "r"))
    tau = np.concatenate([s_next - s, r[..., None]], axis=-1)
    e = (forward(model, np.concatenate([s, a], axis=-1))[0] - tau) / model["out_std"]
    return float(np.sum(e * e) / (s.shape[0] * s.shape[1]))


FD = {"h": 1e-4, "order": 4}
FD_RESOLUTION = 1e-5
"""Gradients are compared at a scale of at least FD_RESOLUTION * |f| (`assert_grad_close`'s scale_floor):
the five-point stencil's rounding error is ~1e-12 |f|, so a key whose gradient is far below |f| (a policy
with little influence in a tiny random case: 1e-5 next to |J| ~ 4) is not held to RTOL relative to its
own, noise-sized, scale. Any gradient above 1e-5 |f| is held to RTOL relative to its own scale."""


def assert_gradient(f, case: oracle.Case, case_key: str, analytic: np.ndarray) -> None:
    numeric = numerical_param_vjp(f, case, case_key, np.array(1.0), **FD)
    floor = FD_RESOLUTION * abs(f(case))
    assert_grad_close(analytic, numeric, f"{case_key} (evaluate vs finite differences)", scale_floor=floor)


@given(case=cases())
def test_dJ_matches_finite_differences(case):
    out = oracle.evaluate(case)
    for key in trainable_keys(oracle.net_params(case, "policy")):
        assert_gradient(J_of, case, f"policy/{key}", out[f"dJ/policy/{key}"])
    assert_gradient(J_of, case, "s0", out["dJ/s0"])


@given(case=cases())
def test_P_and_dP_match_the_readme_formula_and_finite_differences(case):
    out = oracle.evaluate(case)

    def P_of(c: oracle.Case) -> float:  # the README's formula: z_k from the network equations
        policy = oracle.net_params(c, "policy")
        k = n_layers(policy) - 1
        h = (c["s0"] - policy["in_mean"]) / policy["in_std"]
        f = ACTIVATIONS[str(policy["hidden_activation"])].f
        for i in range(k):
            h = f(h @ policy[f"W{i}"] + policy[f"b{i}"])
        z = h @ policy[f"W{k}"] + policy[f"b{k}"]
        return float(c["squash_penalty"] * np.mean(z**2))

    assert P_of(case) == pytest.approx(float(out["P"]), rel=1e-12)
    for key in trainable_keys(oracle.net_params(case, "policy")):
        assert_gradient(P_of, case, f"policy/{key}", out[f"dP/policy/{key}"])


@given(case=cases())
def test_dL_value_matches_finite_differences_with_the_target_fixed(case):
    out = oracle.evaluate(case)
    target = out["ucb"]  # held fixed: perturbing value weights must not move it

    def L_value(c: oracle.Case) -> float:
        V = forward(oracle.net_params(c, "value"), c["s0"])[0][:, 0]
        return float(np.mean((V - target) ** 2))

    assert L_value(case) == pytest.approx(float(out["L_value"]), rel=1e-14)
    for key in trainable_keys(oracle.net_params(case, "value")):
        assert_gradient(L_value, case, f"value/{key}", out[f"dL_value/value/{key}"])


@given(case=cases())
def test_dL_model_matches_finite_differences(case):
    out = oracle.evaluate(case)
    assert L_model_of(case) == pytest.approx(float(out["L_model"]), rel=1e-14)
    for key in trainable_keys(oracle.net_params(case, "model")):
        assert_gradient(L_model_of, case, f"model/{key}", out[f"dL_model/model/{key}"])


# --- compare ----------------------------------------------------------------------------------------------
def test_compare_passes_on_equal_outputs_and_within_tolerance():
    expected = oracle.evaluate(small_case(0))
    oracle.compare(expected, expected)
    nudged = {k: v * (1 + 1e-12) for k, v in expected.items()}
    oracle.compare(expected, {**nudged, "extra/key": np.zeros(3)})
    with pytest.raises(AssertionError):
        oracle.compare(expected, nudged, rtol=1e-13)


def test_compare_names_wrong_missing_misshapen_and_mistyped_keys():
    case = small_case(0, M=3, B=4)
    expected = oracle.evaluate(case)
    actual = dict(expected)
    wrong = expected["dJ/policy/W0"].copy()
    wrong[2, 1] += 1e-3
    actual["dJ/policy/W0"] = wrong
    del actual["J"]
    actual["eta"] = expected["eta"].T  # (B, M) instead of (M, B)
    actual["mu"] = expected["mu"].astype(np.float32)
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, actual)
    message = str(info.value)
    assert "4 of" in message
    row = next(line for line in message.splitlines() if line.startswith("dJ/policy/W0"))
    assert "(3, 5)" in row and "1.000e-03" in row and "(2, 1)" in row  # shape, max abs err, index
    assert "missing keys (1): J" in message
    assert "eta: expected shape (3, 4), got (4, 3)" in message
    assert "mu: expected dtype float64, got float32" in message


def test_compare_fails_on_nan_and_reports_worst_first():
    expected = {"a": np.array([1.0, 2.0]), "b": np.array([[1.0, 1.0]]), "c": np.array(3.0)}
    actual = {"a": np.array([1.0, np.nan]), "b": np.array([[1.0, 1.1]]), "c": np.array(3.0)}
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, actual)
    lines = str(info.value).splitlines()
    rows = [line.split()[0] for line in lines[3:5]]
    assert rows == ["a", "b"] and "inf" in lines[3]
    assert oracle.discrepancies(expected, actual)["b"].index == (0, 1)


def test_compare_orders_failing_keys_by_relative_not_absolute_error():
    """'worst first' is by max rel err: a key off by 1 on a scale of 1000 comes after one off by 0.1 on 1."""
    expected = {"big": np.array([1000.0, 1.0]), "small": np.array([1.0, 0.5])}
    actual = {"big": np.array([1001.0, 1.0]), "small": np.array([1.1, 0.5])}
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, actual)
    table = str(info.value).split("\n\n")[1]  # the table, between the first line and the closing question
    assert [line.split()[0] for line in table.splitlines()[1:]] == ["small", "big"]


@pytest.mark.parametrize(
    ("expected", "actual", "passes"),
    [
        ([np.inf, 1.0], [np.inf, 1.0], True),
        ([-np.inf, 2.0], [-np.inf, 2.0 * (1 + 1e-12)], True),  # scale 2 from the finite entries
        ([np.nan, 1.0], [np.nan, 1.0], True),  # NaN matches NaN
        ([np.inf, 1.0], [-np.inf, 1.0], False),
        ([np.inf, 1.0], [1e308, 1.0], False),
        ([np.inf, 1.0], [np.inf, 7.0], False),
        ([np.inf, 1.0], [np.nan, 1.0], False),
        ([np.nan, 1.0], [np.inf, 1.0], False),
        ([np.nan, 1.0], [0.0, 1.0], False),
        ([1.0, 2.0], [1.0, np.nan], False),
        ([1.0, 2.0], [np.inf, 2.0], False),
    ],
)
def test_compare_matches_non_finite_expected_entries_exactly(expected, actual, passes):
    exp, act = {"k": np.array(expected)}, {"k": np.array(actual)}
    if passes:
        oracle.compare(exp, act)
    else:
        with pytest.raises(AssertionError, match="1 of 1 keys differ"):
            oracle.compare(exp, act)


@given(data=st.data())
def test_compare_scale_ignores_non_finite_entries(data):
    """Next to any inf/NaN entries, a finite entry off by 1e-6 of the finite scale fails, one within rtol passes."""
    size = data.draw(st.integers(2, 6))
    values = np.array(data.draw(st.lists(st.floats(-1e3, 1e3), min_size=size, max_size=size)))
    special = data.draw(st.lists(st.sampled_from([np.inf, -np.inf, np.nan]), min_size=1, max_size=size - 1))
    expected = values.copy()
    expected[:len(special)] = special
    scale = np.abs(expected[len(special):]).max()
    i = data.draw(st.integers(len(special), size - 1))
    near, far = expected.copy(), expected.copy()
    near[i] += 0.5e-10 * scale
    far[i] += 1e-6 * max(scale, 1.0)
    oracle.compare({"k": expected}, {"k": near})
    with pytest.raises(AssertionError):
        oracle.compare({"k": expected}, {"k": far}, atol=0.0)


def test_compare_requires_float64_and_the_doc_says_to_cast():
    expected = oracle.evaluate(small_case(0))
    float32 = {k: v.astype(np.float32) for k, v in expected.items()}
    with pytest.raises(AssertionError, match="dtype mismatches"):
        oracle.compare(expected, float32, rtol=1e-3)
    oracle.compare(expected, {k: np.asarray(v, dtype=np.float64) for k, v in float32.items()}, rtol=1e-5)
    assert "casts its outputs to float64" in " ".join(oracle.compare.__doc__.split())
    doc = _flat_doc()
    assert "casts its outputs to float64 before `compare`" in doc
    assert "oracle.compare(expected, {k: np.asarray(v, dtype=np.float64) for k, v in ours.items()})" in doc
    assert "# float32 or JAX without x64: cast to float64 first" in doc


# --- files and the command line ---------------------------------------------------------------------------
def test_export_and_load_round_trip(tmp_path):
    case = small_case(9)
    path = tmp_path / "case.npz"
    oracle.export(path, case)
    with np.load(path, allow_pickle=False) as f:
        assert int(f["format_version"]) == oracle.FORMAT_VERSION and f["format_version"].shape == ()
        assert str(f["model/hidden_activation"]) == "tanh"
    loaded, expected = oracle.load(path)
    assert list(loaded) == list(case) and all(np.array_equal(loaded[k], case[k]) for k in case)
    assert all(loaded[k].dtype == case[k].dtype for k in case)
    oracle.compare(expected, oracle.evaluate(case), rtol=0.0)
    oracle.save_npz(path, {**case, "format_version": np.array(oracle.FORMAT_VERSION + 1)})
    with pytest.raises(ValueError, match="format_version"):
        oracle.load(path)


@pytest.mark.parametrize("offset", [-1, 1])
def test_load_refuses_an_older_or_newer_format_version(tmp_path, capsys, offset):
    path, version = tmp_path / "case.npz", oracle.FORMAT_VERSION + offset
    oracle.save_npz(path, {**small_case(0), "format_version": np.array(version, dtype=np.int64)})
    message = f"{path}: format_version {version}, this dove_ref reads {oracle.FORMAT_VERSION}; re-export it"
    with pytest.raises(ValueError, match=re.escape(message)):
        oracle.load(path)
    assert oracle.main(["verify", str(path)]) == 2
    assert capsys.readouterr().err.startswith(f"error: {message}")


def test_export_deflates_every_member_and_writes_format_version_as_0d_int64(tmp_path):
    path = tmp_path / "case.npz"
    oracle.export(path, small_case(0))
    with zipfile.ZipFile(path) as zf:
        members = zf.infolist()
    assert len(members) > 1 and all(m.compress_type == zipfile.ZIP_DEFLATED for m in members)
    with np.load(path, allow_pickle=False) as f:
        assert f["format_version"].dtype == np.int64 and f["format_version"].shape == ()


def test_cli_export_check_verify(tmp_path, capsys):
    case_path, theirs = tmp_path / "case.npz", tmp_path / "theirs.npz"
    args = ["export", "--seed", "3", "--out", str(case_path), "--n", "2", "--m", "1", "--M", "2", "--B", "3",
            "--T", "2", "--hidden", "4,3", "--activation", "swish", "--batch", "2"]
    assert oracle.main(args) == 0
    case, expected = oracle.load(case_path)
    assert case["s0"].shape == (3, 2) and expected["eta"].shape == (2, 3)
    assert str(case["policy/hidden_activation"]) == "swish" and case["policy/W2"].shape == (3, 1)

    np.savez(theirs, **expected)
    assert oracle.main(["check", str(case_path), str(theirs)]) == 0
    assert "OK" in capsys.readouterr().out

    bad = {**expected, "sigma": expected["sigma"] * 1.001}
    del bad["dJ/s0"]
    np.savez(theirs, **bad)
    assert oracle.main(["check", str(case_path), str(theirs)]) == 1
    printed = capsys.readouterr().out
    assert "sigma" in printed and "max rel err" in printed and "missing keys (1): dJ/s0" in printed
    assert oracle.main(["check", str(case_path), str(case_path)]) == 2  # the case given as the outputs
    err = capsys.readouterr().err
    assert "case.npz holds expected/* keys: an exported case, not an implementation's outputs" in err

    assert oracle.main(["verify", str(case_path)]) == 0
    assert oracle.main(["keys"]) == 0
    assert "`dJ/policy/{key}`" in capsys.readouterr().out


def test_cli_check_passes_an_error_within_atol(tmp_path, capsys):
    case_path, theirs = tmp_path / "case.npz", tmp_path / "theirs.npz"
    oracle.export(case_path, small_case(0))
    _, expected = oracle.load(case_path)
    np.savez(theirs, **{**expected, "J": expected["J"] + 1e-6})  # off by 1e-6 absolute
    for atol, status in (("0", 1), ("1e-7", 1), ("1e-5", 0)):
        assert oracle.main(["check", str(case_path), str(theirs), "--rtol", "0", "--atol", atol]) == status, atol
    assert capsys.readouterr().out.endswith(f"OK: all {len(expected)} keys match (worst: J, max rel err "
                                            f"{1e-6 / abs(float(expected['J'])):.2e})\n")


def test_a_tolerance_that_would_fail_equal_outputs_is_refused(tmp_path, capsys):
    """rtol = -1 or NaN made every key of two equal sets of outputs 'differ'."""
    case_path = tmp_path / "case.npz"
    oracle.export(case_path, small_case(0))
    _, expected = oracle.load(case_path)
    for name, bad in (("rtol", -1.0), ("rtol", np.nan), ("atol", np.inf), ("atol", True)):
        with pytest.raises(ValueError, match=f"compare: expected {name} to be a finite number >= 0"):
            oracle.compare(expected, expected, **{name: bad})
    for flags in (["check", str(case_path), str(case_path), "--rtol", "nan"],
                  ["check", str(case_path), str(case_path), "--atol", "-1"], ["verify", str(case_path), "--rtol", "x"]):
        with pytest.raises(SystemExit) as stop:
            oracle.main(flags)
        assert stop.value.code == 2 and "expected a finite number >= 0" in capsys.readouterr().err


def test_the_case_functions_name_an_argument_of_the_wrong_type():
    with pytest.raises(ValueError, match="case: expected a mapping of key -> array"):
        oracle.evaluate([])
    for kw, match in (({"n": True}, "expected n to be an integer >= 1, got True"),
                      ({"hidden": 8}, "expected hidden to be a tuple of integers >= 1, got 8"),
                      ({"value_hidden": (8, 0)}, r"expected value_hidden to be a tuple of integers >= 1, got \(8")):
        with pytest.raises(ValueError, match=f"random_case: {match}"):
            oracle.random_case(0, **kw)


@pytest.mark.parametrize(("rel", "status"), [(5e-11, 0), (2e-10, 1)])
def test_cli_check_default_rtol_is_1e_10(tmp_path, capsys, rel, status):
    case_path, theirs = tmp_path / "case.npz", tmp_path / "theirs.npz"
    oracle.export(case_path, small_case(0))
    _, expected = oracle.load(case_path)
    np.savez(theirs, **{key: value * (1 + rel) for key, value in expected.items()})
    assert oracle.main(["check", str(case_path), str(theirs)]) == status
    capsys.readouterr()


@pytest.mark.parametrize(("rel", "status"), [(5e-14, 0), (2e-13, 1)])
def test_cli_verify_default_rtol_is_1e_13(tmp_path, capsys, rel, status):
    path, case = tmp_path / "case.npz", small_case(0)
    oracle.export(path, case, expected={k: v * (1 + rel) for k, v in oracle.evaluate(case).items()})
    assert oracle.main(["verify", str(path)]) == status
    assert capsys.readouterr().out.startswith(f"{'FAIL' if status else 'OK'}: {path}\n")


def test_cli_runs_as_a_module(tmp_path):
    out = tmp_path / "c.npz"
    cmd = [sys.executable, "-m", "dove_ref.oracle", "export", "--seed", "1", "--out", str(out), "--T", "1"]
    result = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    assert out.exists() and f"format_version {oracle.FORMAT_VERSION}" in result.stdout


def test_cli_check_and_verify_refuse_a_file_without_expected_outputs(tmp_path, capsys):
    case_path, bare, theirs = tmp_path / "case.npz", tmp_path / "bare.npz", tmp_path / "theirs.npz"
    case = small_case(1)
    oracle.export(case_path, case)
    oracle.save_npz(bare, {**case, "format_version": np.array(oracle.FORMAT_VERSION, dtype=np.int64)})
    np.savez(theirs, **oracle.evaluate(case))
    assert oracle.main(["check", str(bare), str(theirs)]) == 2
    assert oracle.main(["verify", str(bare)]) == 2
    out, err = capsys.readouterr()
    assert "OK" not in out and err.count("no expected/* keys, nothing to compare") == 2
    _, expected = oracle.load(case_path)
    oracle.save_npz(bare, {**case, **{f"expected/{k}": v for k, v in expected.items() if k != "J"},
                           "format_version": np.array(oracle.FORMAT_VERSION, dtype=np.int64)})
    assert oracle.main(["verify", str(bare), str(case_path)]) == 1
    out = capsys.readouterr().out
    assert f"FAIL: {bare}" in out and "outputs not stored in the file (1): J" in out and f"OK: {case_path}" in out
    oracle.save_npz(bare, {**case, **{f"expected/{k}": v for k, v in expected.items() if k != "J"},
                           "expected/extra": np.zeros(1), "expected/mu": expected["mu"] + 1.0,
                           "format_version": np.array(oracle.FORMAT_VERSION, dtype=np.int64)})
    assert oracle.main(["verify", str(bare)]) == 1
    out = capsys.readouterr().out  # every problem of the file named, each as what it is
    assert "oracle mismatch: 1 of " in out and "mu" in out and "missing keys" not in out
    assert "outputs not stored in the file (1): J" in out
    assert "stored outputs that evaluate does not compute (1): extra" in out


def _unreadable(kind: str, good: Path) -> bytes:
    """The bytes of a file that is not an .npz of arrays; `good` is an exported file."""
    data = good.read_bytes()
    if kind == "empty":
        return b""
    if kind == "truncated":
        return data[:len(data) // 2]
    if kind in ("corrupt_header", "corrupt_data"):  # a member's name in its header / its deflated bytes
        flipped = bytearray(data)
        flipped[len(data) // (3 if kind == "corrupt_header" else 2)] ^= 0xFF
        return bytes(flipped)
    if kind == "text":
        return b"eta,mu\n1,2\n"
    buffer = io.BytesIO()
    if kind == "npy":
        np.save(buffer, np.zeros(3))
    elif kind == "object_array":
        np.savez(buffer, eta=np.array([None], dtype=object))
    else:  # a zip whose member is no .npy
        with zipfile.ZipFile(buffer, "w") as zf:
            zf.writestr("eta.txt", "1, 2")
    return buffer.getvalue()


@pytest.mark.parametrize("kind", ["empty", "truncated", "corrupt_header", "corrupt_data", "text", "npy",
                                  "object_array", "zip_of_text"])
def test_cli_exits_2_with_one_line_naming_an_unreadable_file(tmp_path, capsys, kind):
    good, bad = tmp_path / "good.npz", tmp_path / "bad.npz"
    oracle.export(good, small_case(0))
    bad.write_bytes(_unreadable(kind, good))
    with pytest.raises(ValueError, match=re.escape(f"{bad}: not a")):
        oracle.load_npz(bad)
    for argv in (["check", str(bad), str(good)], ["check", str(good), str(bad)], ["verify", str(bad), str(good)]):
        assert oracle.main(argv) == 2, argv
        out, err = capsys.readouterr()
        assert err.startswith(f"error: {bad}: not a") and err.count("\n") == 1, (argv, err)
        assert out == ("" if argv[0] == "check" else f"OK: {good}\n"), argv  # verify goes on to the next file


def test_load_npz_lets_an_unopenable_file_raise_its_oserror(tmp_path):
    with pytest.raises(FileNotFoundError, match=re.escape("missing.npz")):
        oracle.load_npz(tmp_path / "missing.npz")
    with pytest.raises(IsADirectoryError):
        oracle.load_npz(tmp_path)


@pytest.mark.parametrize("version", [np.array(str(oracle.FORMAT_VERSION)), np.array([oracle.FORMAT_VERSION] * 2),
                                     np.array(float(oracle.FORMAT_VERSION))])
def test_load_refuses_a_format_version_that_is_no_0d_integer(tmp_path, capsys, version):
    path = tmp_path / "case.npz"
    oracle.save_npz(path, {**small_case(0), "format_version": version})
    with pytest.raises(ValueError, match=re.escape(f"{path}: expected format_version as a 0-d integer array")):
        oracle.load(path)
    assert oracle.main(["verify", str(path)]) == 2
    assert capsys.readouterr().err.startswith(f"error: {path}: expected format_version")


def test_cli_verify_names_the_file_of_an_invalid_case(tmp_path, capsys):
    path, case = tmp_path / "case.npz", small_case(0)
    oracle.export(path, {**case, "gamma": np.array(1.0)}, expected=oracle.evaluate(case))
    assert oracle.main(["verify", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: invalid oracle case:") and "gamma: expected a value in [0, 1)" in err


@pytest.mark.parametrize(("option", "message"), [
    (["--seed", "-1"], "argument --seed: expected a seed, an integer >= 0, got '-1'"),
    (["--out", "{tmp}/no_such_directory/c.npz"], "argument --out: cannot write '{tmp}/no_such_directory/c.npz': "),
    (["--out", "{tmp}"], "argument --out: cannot write '{tmp}': "),
])
def test_cli_export_rejects_a_bad_seed_or_out_path(tmp_path, capsys, option, message):
    given = {"--seed": "0", "--out": str(tmp_path / "c.npz"), option[0]: option[1].format(tmp=tmp_path)}
    with pytest.raises(SystemExit) as info:
        oracle.main(["export", *(word for pair in given.items() for word in pair)])
    err = capsys.readouterr().err
    assert info.value.code == 2 and message.format(tmp=tmp_path) in err and err.startswith("usage:"), err
    assert not (tmp_path / "c.npz").exists()


@pytest.mark.parametrize("option", [["--hidden", "0"], ["--hidden", "8,0"], ["--T", "0"], ["--M", "-1"],
                                    ["--batch", "0"], ["--n", "x"]])
def test_cli_export_rejects_sizes_below_one(tmp_path, capsys, option):
    with pytest.raises(SystemExit) as info:
        oracle.main(["export", "--seed", "0", "--out", str(tmp_path / "c.npz"), *option])
    assert info.value.code == 2 and f"argument {option[0]}" in capsys.readouterr().err
    assert not (tmp_path / "c.npz").exists()


# --- golden cases -----------------------------------------------------------------------------------------
def test_golden_files_are_the_golden_cases():
    assert sorted(p.stem for p in GOLDEN.glob("*.npz")) == sorted(oracle.GOLDEN_CASES)


@pytest.mark.parametrize("name", sorted(oracle.GOLDEN_CASES))
def test_golden_case_is_reproduced(name):
    """Today's code reproduces the committed outputs bit for bit (or to 1e-13 relative, with a warning)."""
    path = GOLDEN / f"{name}.npz"
    case, expected = oracle.load(path)  # also checks format_version
    actual = oracle.evaluate(case)
    assert list(actual) == list(expected), "keys changed: bump FORMAT_VERSION and regenerate (the README)"
    differ = [k for k in expected if not (actual[k].dtype == expected[k].dtype and
                                          np.array_equal(actual[k].view(np.uint64), expected[k].view(np.uint64)))]
    if differ:
        try:
            oracle.compare(expected, actual, rtol=GOLDEN_RTOL)
        except AssertionError as err:
            raise AssertionError(
                f"{path.name}: today's dove_ref no longer reproduces the golden outputs. If the mathematics "
                f"changed on purpose, bump FORMAT_VERSION and run `python -m dove_ref.oracle golden tests/golden`."
                f"\n{err}"
            ) from None
        warnings.warn(f"{path.name}: not bit-identical (within {GOLDEN_RTOL:g}) in {', '.join(differ)}", stacklevel=1)


def test_golden_files_are_small():
    for path in GOLDEN.glob("*.npz"):
        assert path.stat().st_size < 40_000, path


def test_write_golden_is_deterministic(tmp_path):
    a, b = oracle.write_golden(tmp_path / "a"), oracle.write_golden(tmp_path / "b")
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]


@pytest.mark.parametrize("name", sorted(oracle.GOLDEN_CASES))
def test_golden_files_hold_random_case_of_golden_cases(name):
    """The golden cases are random_case(**GOLDEN_CASES[name]) bit for bit (no scalar is fixed there)."""
    case, _ = oracle.load(GOLDEN / f"{name}.npz")
    made = oracle.random_case(**oracle.GOLDEN_CASES[name])
    assert list(case) == list(made)
    assert all(case[k].dtype == made[k].dtype and np.array_equal(case[k], made[k]) for k in made)


# --- documentation ----------------------------------------------------------------------------------------
def _doc() -> str:
    readme = (ROOT / "README.md").read_text()
    assert "## Use as an oracle" in readme, "the README has no section 'Use as an oracle'"
    return readme.split("## Use as an oracle", 1)[1].split("\n## ", 1)[0]


def test_doc_mirrors_every_case_and_output_key():
    doc = _doc()
    missing = [key for key in (*oracle.CASE_KEYS, *oracle.OUTPUT_KEYS) if f"`{key}`" not in doc]
    assert not missing, f"the README does not document {missing}"
    rows = [line for line in (oracle.key_table(oracle.CASE_KEYS) + "\n" + oracle.key_table(oracle.OUTPUT_KEYS))
            .splitlines()[2:] if line.startswith("| `")]
    stale = [row for row in rows if row not in doc]
    assert not stale, "the README's key tables differ from `python -m dove_ref.oracle keys`:\n" + "\n".join(stale)
    assert f"format_version = {oracle.FORMAT_VERSION}" in doc
    for phrase in ("sqrt(var + eps_sigma)", "in_std", "tanh", "gamma^T", "python -m dove_ref.oracle golden"):
        assert phrase in doc


def _flat_doc() -> str:
    """The oracle section with every run of whitespace as one space (phrases across line breaks)."""
    return " ".join(_doc().split())


def test_doc_example_table_is_what_compare_prints():
    """The README's example mismatch, rebuilt as its text describes, prints exactly the README's lines."""
    expected = oracle.evaluate(oracle.random_case(0))
    actual = dict(expected)
    actual["dJ/policy/W0"] = expected["dJ/policy/W0"].copy()
    actual["dJ/policy/W0"][1, 3] *= 1.01
    actual["dJ/s0"] = expected["dJ/s0"].copy()
    actual["dJ/s0"][2, 0] += 3e-9 * np.abs(expected["dJ/s0"]).max()
    del actual["J"]
    actual["eta"], actual["mu"] = expected["eta"].T, expected["mu"].astype(np.float32)
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, actual)
    lines = str(info.value).splitlines()
    assert lines[0].startswith(f"oracle mismatch: 5 of {len(expected)} keys differ")
    doc = _doc()
    absent = [line for line in lines if line and f"    {line}\n" not in doc]
    assert not absent, f"the README's example table is stale: {absent}"


def test_doc_describes_discrepancies_and_format_table_as_they_are():
    expected = oracle.evaluate(small_case(0))
    actual = {**{k: v for k, v in expected.items() if k != "J"}, "mu": expected["mu"][:1],
              "eta": expected["eta"] * 1.5}
    rows = oracle.discrepancies(expected, actual)
    assert "J" not in rows and "mu" not in rows and rows["eta"].max_rel == pytest.approx(0.5)
    doc = _flat_doc()
    assert "missing keys and shape or dtype mismatches have no row" in doc
    snippet = "print(oracle.format_table(list(oracle.discrepancies(expected, actual).values())))"
    assert f"`{snippet}`" in doc
    table = oracle.format_table(list(rows.values()))
    assert isinstance(table, str) and table.splitlines()[0].startswith("key") and "eta" in table


def test_doc_states_the_cli_exit_codes():
    doc = _flat_doc()
    assert "exits 1 if anything differs" in doc and "exits 1 if any file fails" in doc
    assert "Both exit 2" in doc and "holds no `expected/*` keys" in doc


def test_doc_says_regenerated_golden_files_are_byte_identical_only_where_they_were_made():
    doc = _flat_doc()  # another BLAS changes last bits (the golden test's warning): not a reason to commit
    assert "byte-identical on the machine that made them" in doc and "within `verify`'s default `--rtol 1e-13`" in doc
    assert "do not commit regenerated files unless the mathematics changed" in doc


# --- the independent PyTorch implementation ---------------------------------------------------------------
def test_torch_implementation_agrees(capsys):
    try:
        import torch  # noqa: F401
    except ImportError as err:
        pytest.skip(f"torch is not installed: examples/torch_oracle.py needs it (pip install torch) ({err})")
    golden = sorted(GOLDEN.glob("*.npz"))
    status = load_example("torch_oracle").main([str(path) for path in golden])
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert f"OK: every key of {4 + len(golden)} cases" in printed and "dJ/policy/W0" in printed
    assert all(f"{path.stem}: {path}, its stored outputs" in printed for path in golden) and len(golden) == 4


def test_torch_oracle_takes_help_and_refuses_an_unreadable_file(tmp_path, capsys):
    # it read "--help" as a golden file's path and stopped on a FileNotFoundError
    pytest.importorskip("torch", reason="torch is not installed: examples/torch_oracle.py needs it")
    script = load_example("torch_oracle")
    with pytest.raises(SystemExit) as helped:
        script.main(["--help"])
    assert helped.value.code == 0 and "golden files (.npz)" in capsys.readouterr().out
    (tmp_path / "text.npz").write_text("not an archive")
    for path in (tmp_path / "missing.npz", tmp_path / "text.npz"):
        with pytest.raises(SystemExit) as refused:
            script.main([str(path)])
        assert refused.value.code == 2
        assert f"{path}: cannot be read as a golden file" in capsys.readouterr().err


def test_golden_into_a_path_through_a_file_is_a_usage_error(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    for directory in (tmp_path / "f", tmp_path / "f" / "golden"):
        with pytest.raises(SystemExit) as exit_info:
            oracle.main(["golden", str(directory)])
        assert exit_info.value.code == 2
        assert f"golden: {directory}: a file is in the way of the directory" in capsys.readouterr().err
