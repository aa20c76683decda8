"""The oracle as another implementation's tests use it: part of the outputs, edge cases from the command line,
and messages that point at the cause (a case from another seed, a transposed weight, a wrong s0)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dove_ref import oracle, oracle_files
from tests.oracle_helpers import small_case

ROLLOUT_KEYS = ["eta", "mu", "sigma", "ucb", "J", "dJ/*"]


def rollout_outputs(expected: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What an implementation of eqs. (3)-(5) and dJ alone returns."""
    return {key: value for key, value in expected.items() if key in ("eta", "mu", "sigma", "ucb", "J")
            or key.startswith("dJ/")}


# --- compare(keys=...) ----------------------------------------------------------------------------------
def test_compare_with_keys_checks_only_the_matching_keys():
    expected = oracle.evaluate(small_case(0))
    mine = rollout_outputs(expected)
    oracle.compare(expected, mine, keys=ROLLOUT_KEYS)
    with pytest.raises(AssertionError, match="missing keys"):
        oracle.compare(expected, mine)  # all keys: L_value, L_model, adam/* are missing
    selected = oracle.select(expected, ROLLOUT_KEYS)
    assert list(selected) == list(mine) and all(selected[k] is expected[k] for k in selected)


def test_compare_with_keys_still_fails_a_wrong_selected_key():
    expected = oracle.evaluate(small_case(0))
    mine = {**rollout_outputs(expected), "dJ/s0": expected["dJ/s0"] * (1 + 1e-6)}
    with pytest.raises(AssertionError, match=r"1 of \d+ keys differ[\s\S]*dJ/s0"):
        oracle.compare(expected, mine, keys=ROLLOUT_KEYS)
    oracle.compare(expected, mine, keys=["eta", "mu"])  # dJ/s0 not selected


@pytest.mark.parametrize(("keys", "message"), [
    (["eta", "dJ/polcy/*"], "no key of expected matches 'dJ/polcy/*'"),
    ("eta", "expected a non-empty list of key patterns"),  # a bare string would be matched letter by letter
    ([], "expected a non-empty list of key patterns"),
    ([1], "expected a non-empty list of key patterns"),
    (3, "expected a non-empty list of key patterns"),
])
def test_compare_refuses_keys_that_would_compare_nothing_or_something_else(keys, message):
    expected = oracle.evaluate(small_case(0))
    with pytest.raises(ValueError) as info:
        oracle.compare(expected, expected, keys=keys)
    assert message in str(info.value)


# --- messages that point at the cause ----------------------------------------------------------------------
def test_compare_asks_about_the_case_when_every_key_differs():
    expected, other = oracle.evaluate(small_case(0)), oracle.evaluate(small_case(1))
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, other)
    assert str(info.value).endswith("every key differs: were these outputs computed from this case (its seed and "
                                    "sizes)?")
    for partial in ({}, {k: v.astype(np.float32) for k, v in other.items()}):  # a cast or a file, not the case
        with pytest.raises(AssertionError) as info:
            oracle.compare(expected, partial)
        assert "every key differs" not in str(info.value)
    wrong_eta = {**expected, "eta": expected["eta"] + 1.0}
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, wrong_eta)
    assert "every key differs" not in str(info.value)


def test_check_case_says_where_it_read_the_sizes_it_expects():
    case = small_case(0)
    with pytest.raises(ValueError) as info:
        oracle.check_case({**case, "s0": case["s0"][:, :2]})  # n = 2 read off s0, 3 everywhere else
    message = str(info.value)
    assert "policy/W0: expected input size 2 (n from s0), got shape (3, 5)" in message
    assert "model/W0: expected input size 4 (n + m, n from s0, m from policy/W1), got shape (3, 5, 5)" in message
    assert "in_mean" not in message and "in_std" not in message  # they agree with their weights: s0 is what differs
    assert "nn.Linear" not in message  # no weight here looks transposed


def test_check_case_names_the_layout_of_a_transposed_weight():
    case = small_case(0)
    with pytest.raises(ValueError) as info:
        oracle.check_case({**case, "policy/W0": case["policy/W0"].T.copy()})  # nn.Linear's (d_out, d_in)
    message = str(info.value)
    assert "policy/W0: expected input size 3 (n from s0), got shape (5, 3); W is (d_in, d_out), applied as h @ W " \
           "(torch's nn.Linear.weight is W.T)" in message
    assert "policy/in_mean" not in message  # it is (n,), as documented: the weight is what is wrong


# --- the command line --------------------------------------------------------------------------------------
@pytest.mark.parametrize("scalars", [{"beta": 0.0}, {"gamma": 0.0}, {"squash_penalty": 0.0, "beta": 1.5},
                                     {"eps_sigma": 1e-8}])
def test_cli_export_fixes_the_scalars_it_is_given(tmp_path, scalars):
    path = tmp_path / "c.npz"
    flags = [word for name, value in scalars.items() for word in (f"--{name}", repr(value))]
    assert oracle.main(["export", "--seed", "0", "--out", str(path), *flags]) == 0
    case, _ = oracle.load(path)
    assert all(case[name] == value for name, value in scalars.items())
    drawn = oracle.random_case(0, **scalars)
    assert set(case) == set(drawn) and all(np.array_equal(case[k], drawn[k]) for k in case)


@pytest.mark.parametrize(("flags", "message"), [
    (["--beta", "-1"], "argument --beta: expected a value >= 0, got -1.0"),
    (["--gamma", "1"], "argument --gamma: expected a value in [0, 1), got 1.0"),
    (["--eps_sigma", "nan"], "argument --eps_sigma: expected finite values, got nan"),
    (["--gamma", "1", "--beta", "-1"], "argument --gamma: expected a value in [0, 1), got 1.0; argument --beta: "),
])
def test_cli_export_refuses_a_scalar_out_of_its_range(tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as info:
        oracle.main(["export", "--seed", "0", "--out", str(tmp_path / "c.npz"), *flags])
    assert info.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "c.npz").exists()


def test_cli_check_only_compares_the_matching_keys(tmp_path, capsys):
    case_path, theirs = tmp_path / "case.npz", tmp_path / "theirs.npz"
    oracle.export(case_path, small_case(0))
    _, expected = oracle.load(case_path)
    np.savez(theirs, **rollout_outputs(expected))
    assert oracle.main(["check", str(case_path), str(theirs), "--only", ",".join(ROLLOUT_KEYS)]) == 0
    assert capsys.readouterr().out.startswith(f"OK: {len(rollout_outputs(expected))} keys match (worst: ")
    assert oracle.main(["check", str(case_path), str(theirs)]) == 1
    assert oracle.main(["check", str(case_path), str(theirs), "--only", "eta, L_valu"]) == 2
    assert "error: --only: no key of expected matches 'L_valu'" in capsys.readouterr().err
    assert oracle.main(["check", str(case_path), str(theirs), "--only", "eta, mu"]) == 0  # spaces after commas
    with pytest.raises(SystemExit):
        oracle.main(["check", str(case_path), str(theirs), "--only", "eta,,mu"])
    assert "argument --only: expected comma-separated key patterns" in capsys.readouterr().err


def test_cli_check_refuses_an_invalid_case_as_verify_does(tmp_path, capsys):
    case_path, theirs = tmp_path / "case.npz", tmp_path / "theirs.npz"
    case = small_case(0)
    expected = oracle.evaluate(case)
    oracle.export(case_path, {**case, "s0": case["s0"].astype(np.float32)}, expected=expected)
    np.savez(theirs, **expected)
    assert oracle.main(["check", str(case_path), str(theirs)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {case_path}: invalid oracle case:") and "s0: expected float64, got float32" in err


def test_load_reference_returns_a_valid_exported_case_and_refuses_what_check_refuses(tmp_path):
    case = small_case()
    oracle.export(tmp_path / "case.npz", case)
    loaded, expected = oracle.load_reference(tmp_path / "case.npz")
    assert loaded.keys() == case.keys() and all(np.array_equal(loaded[k], case[k]) for k in case)
    assert expected.keys() == oracle.evaluate(case).keys()
    oracle.export(tmp_path / "empty.npz", case, {})
    with pytest.raises(ValueError, match=r"empty.npz: no expected/\* keys, nothing to compare"):
        oracle.load_reference(tmp_path / "empty.npz")
    oracle.export(tmp_path / "bad.npz", {**case, "gamma": np.array(1.5)}, expected)
    with pytest.raises(ValueError, match=r"bad.npz: invalid oracle case:\n  gamma"):
        oracle.load_reference(tmp_path / "bad.npz")


def test_cli_golden_writes_into_the_checkouts_directory_by_default_whatever_the_cwd(tmp_path, capsys, monkeypatch):
    checkout = tmp_path / "checkout" / "tests" / "golden"  # stands in for dove_ref's own checkout
    monkeypatch.setattr(oracle_files, "GOLDEN_DIR", checkout)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tests" / "golden").mkdir(parents=True)  # another project's golden files, not ours to write
    with pytest.raises(SystemExit) as info:
        oracle.main(["golden"])  # no checkout beside dove_ref: an installed copy
    assert info.value.code == 2 and f"golden: no {checkout} (dove_ref is not run from a checkout)" in \
        capsys.readouterr().err
    checkout.mkdir(parents=True)
    assert oracle.main(["golden"]) == 0
    assert sorted(p.stem for p in checkout.glob("*.npz")) == sorted(oracle.GOLDEN_CASES)
    assert list((tmp_path / "tests" / "golden").iterdir()) == []
    assert oracle.main(["golden", "elsewhere/new"]) == 0
    assert len(list((tmp_path / "elsewhere" / "new").glob("*.npz"))) == len(oracle.GOLDEN_CASES)


def test_the_default_golden_directory_is_this_checkouts():
    assert oracle_files.GOLDEN_DIR == Path(__file__).resolve().parent / "golden"


@pytest.mark.parametrize(("name", "value"), [("gamma", "0.5"), ("beta", True), ("eps_sigma", [1e-3])])
def test_random_case_refuses_a_scalar_that_is_no_number(name, value):
    with pytest.raises(ValueError, match=f"random_case: expected {name} to be a number or None, got"):
        small_case(0, **{name: value})


def test_select_names_an_argument_that_is_no_mapping():
    with pytest.raises(ValueError, match="select expected: expected a mapping"):
        oracle.select(None, ["eta"])


def test_compare_of_a_single_key_does_not_ask_about_the_case():
    with pytest.raises(AssertionError) as info:
        oracle.compare({"J": np.array(1.0)}, {"J": np.array(2.0)})
    assert "1 of 1 keys differ" in str(info.value) and "every key differs" not in str(info.value)
