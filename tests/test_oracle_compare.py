"""`oracle.compare`: tolerances, its messages for wrong, missing, misshapen and mistyped keys (worst first),
non-finite entries, and the float64 it requires."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dove_ref import oracle
from tests.oracle_helpers import flat_oracle_doc, small_case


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
    doc = flat_oracle_doc()
    assert "casts its outputs to float64 before `compare`" in doc
    assert "oracle.compare(expected, {k: np.asarray(v, dtype=np.float64) for k, v in ours.items()})" in doc
    assert "# float32 or JAX without x64: cast to float64 first" in doc


def test_a_key_of_all_zeros_that_differs_has_an_infinite_relative_error_and_comes_first():
    expected = {"zero": np.zeros(2), "half": np.array([1.0, 2.0])}
    actual = {"zero": np.array([0.0, 1e-3]), "half": np.array([1.0, 3.0])}
    rows = oracle.discrepancies(expected, actual)
    assert rows["zero"].max_rel == np.inf and rows["zero"].scale == 0.0 and rows["half"].max_rel == 0.5
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, actual)
    table = str(info.value).split("\n\n")[1]
    assert [line.split()[0] for line in table.splitlines()[1:]] == ["zero", "half"]
