"""Oracle cases: `random_case`'s reproducible draws, key layout and overrides, and `check_case`'s messages for
missing keys, wrong shapes and dtypes, non-finite values and scalars outside their documented ranges."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dove_ref import oracle
from dove_ref.mlp import trainable_keys
from tests.oracle_helpers import flat_oracle_doc, small_case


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
        (lambda c: c.update({"policy/W01": c["policy/W1"]}),  # was a KeyError 'W2' in mlp
         "policy/W01: not a layer key; expected W0, W1, ... (ASCII digits, no leading zero)"),
        (lambda c: c.update({"value/b00": c["value/b0"]}), "value/b00: not a layer key; expected b0, b1, ..."),
        (lambda c: c.update({"model/W\u00b2": c["model/W1"]}), "model/W\u00b2: not a layer key"),  # int() refused it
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
    assert "fixing one changes no other key of the case" in flat_oracle_doc()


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


def test_check_case_names_an_empty_s0():
    case = small_case(0)
    assert _problems({**case, "s0": case["s0"][:0]}) == ["  s0: expected shape (B, n) with B >= 1, got (0, 3)"]


def test_check_case_names_an_adam_v_of_another_shape_than_its_parameter():
    case = small_case(0)
    assert _problems({**case, "adam/v/W0": np.zeros((2, 2))}) == [
        "  adam/v/W0: expected shape (3, 5) (of adam/param/W0), got (2, 2)"]


def test_check_case_refuses_a_float_key_outside_the_contract_unless_float64():
    case = small_case(0)
    assert _problems({**case, "extra": np.zeros(2, dtype=np.float32)}) == ["  extra: expected float64, got float32"]
    assert _problems({**case, "extra": np.zeros(2), "note": np.array("x")}) == []  # ignored otherwise


def test_check_case_names_a_layer_whose_input_is_not_the_previous_layers_output():
    case = small_case(0)  # policy W0 (3, 5), W1 (5, 2)
    assert _problems({**case, "policy/W1": np.zeros((4, 2))}) == [
        "  policy/W1: input size 4 != output size of policy/W0"]
