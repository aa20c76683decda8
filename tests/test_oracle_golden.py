"""The committed golden files: today's code reproduces them, they are `random_case` of GOLDEN_CASES and
deterministic, and the independent PyTorch implementation (examples/torch_oracle.py) agrees with them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dove_ref import oracle
from tests.builders import ROOT, load_example

GOLDEN = ROOT / "tests" / "golden"

GOLDEN_RTOL = 1e-13
"""Accepted relative error against a golden file when the bits differ (another BLAS or summation order)."""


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
    case = oracle.random_case(0, n=2, m=1, M=2, B=2, T=1, hidden=(3,), batch=2)
    oracle.export(tmp_path / "no_outputs.npz", case, {})  # it printed OK, having compared nothing
    oracle.export(tmp_path / "no_T.npz", {k: v for k, v in case.items() if k != "T"}, oracle.evaluate(case))
    for path, why in ((tmp_path / "missing.npz", "cannot be read as an oracle case file"),
                      (tmp_path / "text.npz", "not an .npz file"), (tmp_path / "no_outputs.npz", "no expected/* keys"),
                      (tmp_path / "no_T.npz", "invalid oracle case")):
        with pytest.raises(SystemExit) as refused:
            script.main([str(path)])
        assert refused.value.code == 2
        assert f"{path} is not a golden file to check against ({why}" in capsys.readouterr().err


def test_golden_into_a_path_through_a_file_is_a_usage_error(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    for directory in (tmp_path / "f", tmp_path / "f" / "golden"):
        with pytest.raises(SystemExit) as exit_info:
            oracle.main(["golden", str(directory)])
        assert exit_info.value.code == 2
        assert f"golden: {directory}: a file is in the way of the directory" in capsys.readouterr().err


def test_torch_oracle_fails_a_golden_file_off_by_more_than_its_tolerance(tmp_path, capsys):
    pytest.importorskip("torch", reason="torch is not installed: examples/torch_oracle.py needs it")
    script = load_example("torch_oracle")
    case = oracle.random_case(0, n=2, m=1, M=2, B=2, T=1, hidden=(3,), batch=2)
    path = tmp_path / "off.npz"
    oracle.export(path, case, {k: v * (1 + 1e-6) for k, v in oracle.evaluate(case).items()})
    assert script.main([str(path)]) == 1
    printed = capsys.readouterr().out
    assert "FAIL (tolerance 1e-10):" in printed and f"off ({path}, its stored outputs):" in printed


def test_torch_oracle_lists_the_keys_by_pattern_then_layer():
    pytest.importorskip("torch", reason="torch is not installed: examples/torch_oracle.py needs it")
    order = load_example("torch_oracle")._key_order
    keys = ["dJ/policy/b10", "dJ/policy/W10", "dJ/policy/b0", "dJ/policy/W2", "dJ/policy/W0", "J", "eta"]
    assert sorted(keys, key=order) == ["eta", "J", "dJ/policy/W0", "dJ/policy/b0", "dJ/policy/W2", "dJ/policy/W10",
                                       "dJ/policy/b10"]
