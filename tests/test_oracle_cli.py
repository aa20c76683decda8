"""The oracle's files and command line: export/load round trips and format_version, `check`/`verify`/`export`
exit codes and tolerances, and one-line errors for unreadable files and bad arguments."""

from __future__ import annotations

import io
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from dove_ref import oracle
from tests.builders import ROOT
from tests.oracle_helpers import small_case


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


def test_load_npz_reads_an_empty_npz_and_names_what_a_non_npz_file_is(tmp_path):
    empty = tmp_path / "empty.npz"
    np.savez(empty)  # an archive of no arrays: an implementation that wrote nothing
    assert oracle.load_npz(empty) == {}
    npy = tmp_path / "a.npz"
    with open(npy, "wb") as f:
        np.save(f, np.zeros(3))
    with pytest.raises(ValueError, match=re.escape(f"{npy}: not an .npz file (a .npy file)")):
        oracle.load_npz(npy)
    (tmp_path / "nothing.npz").write_bytes(b"")
    with pytest.raises(ValueError, match=re.escape("not an .npz file (it is empty)")):
        oracle.load_npz(tmp_path / "nothing.npz")


def test_cli_verify_exits_2_if_any_file_is_unreadable_even_when_a_later_one_fails(tmp_path, capsys):
    bad, failing, case = tmp_path / "bad.npz", tmp_path / "failing.npz", small_case(0)
    bad.write_bytes(b"eta,mu\n1,2\n")
    oracle.export(failing, case, expected={k: v * (1 + 1e-6) for k, v in oracle.evaluate(case).items()})
    assert oracle.main(["verify", str(bad), str(failing)]) == 2
    assert oracle.main(["verify", str(failing), str(bad)]) == 2
    out = capsys.readouterr().out
    assert out.count(f"FAIL: {failing}") == 2
