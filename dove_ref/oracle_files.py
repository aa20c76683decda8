"""The oracle's files and command line: reproducible .npz IO, `export`/`load`, `main`.

An exported file is one .npz of the case's keys, `expected/{output key}` for each of `evaluate`'s outputs
and a 0-d int64 `format_version`. `dove_ref.oracle` re-exports every name here, and its
`python -m dove_ref.oracle export|check|verify|golden|keys` runs `main`.

`export`, `load` and `main` need the contract (`evaluate`, `FORMAT_VERSION`, ...) of `dove_ref.oracle`,
which imports this module: they import it when called, never at import time, so there is no import cycle.
"""

from __future__ import annotations

import argparse
import sys
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TypeVar

import numpy as np

from dove_ref.flags import parse_widths, positive_int, seed_int, tolerance
from dove_ref.mlp import ACTIVATIONS
from dove_ref.oracle_cases import check_case
from dove_ref.oracle_compare import compare, discrepancies, select

__all__ = ["EXPECTED_PREFIX", "export", "load", "load_npz", "load_reference", "main", "save_npz"]

EXPECTED_PREFIX = "expected/"
"""In an exported file, `evaluate`'s outputs are stored as `expected/{output key}`."""

GOLDEN_DIR = Path(__file__).resolve().parents[1] / "tests" / "golden"
"""Where `golden` writes by default: the checkout's tests/golden, beside this package (an editable install);
an installed copy has none, and then `golden` needs a directory."""


# --- files ---------------------------------------------------------------------------------------------
def save_npz(path: str | Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write `arrays` as a compressed .npz, byte-for-byte reproducible (fixed timestamps), no pickles."""
    with zipfile.ZipFile(path, "w") as zf:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with zf.open(info, "w") as f:
                np.lib.format.write_array(f, np.asarray(value), allow_pickle=False)


_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
"""How a zip archive (an .npz) begins: with a file, or empty."""


def load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Every array of an .npz file, loaded without pickles. OSError if the file cannot be opened, ValueError
    naming it if it is no .npz of arrays (empty, truncated, corrupt, a .npy, pickled objects)."""
    with open(path, "rb") as fh:  # missing, a directory, no permission: an OSError that names the file
        head = fh.read(4)
        fh.seek(0)
        if head not in _ZIP_MAGIC:  # np.load would read a .npy, or try a pickle and talk of trusting it
            what = "it is empty" if not head else "a .npy file" if head == b"\x93NUM" else "not a zip archive"
            raise ValueError(f"{path}: not an .npz file ({what})")
        try:
            with np.load(fh, allow_pickle=False) as f:
                arrays = {key: f[key] for key in f.files}
        except Exception as err:  # corrupt bytes raise anything: BadZipFile, zlib.error, EOFError, OSError, ...
            detail = " ".join(str(err).split()) or type(err).__name__  # one line
            raise ValueError(f"{path}: not a readable .npz file ({detail})") from err
    for key, value in arrays.items():  # np.load gives the bytes of a member that is no .npy array
        if not isinstance(value, np.ndarray):
            raise ValueError(f"{path}: not a readable .npz file (member {key!r} is no .npy array)")
    return arrays


def export(path: str | Path, case: Mapping[str, np.ndarray], expected: Mapping[str, np.ndarray] | None = None) -> None:
    """Write one file: the case, `expected/{key}` for every output (evaluated here if not given), format_version."""
    from dove_ref.oracle import FORMAT_VERSION, evaluate  # when called: dove_ref.oracle imports this module

    expected = evaluate(case) if expected is None else expected
    save_npz(path, {**case, **{EXPECTED_PREFIX + k: v for k, v in expected.items()},
                    "format_version": np.array(FORMAT_VERSION, dtype=np.int64)})


def load(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(case, expected) from a file written by `export`; ValueError if its format_version is not ours."""
    from dove_ref.oracle import FORMAT_VERSION  # when called: dove_ref.oracle imports this module

    arrays = load_npz(path)
    if "format_version" not in arrays:
        raise ValueError(f"{path}: no format_version; not a file written by dove_ref.oracle export")
    stored = arrays.pop("format_version")
    if stored.shape != () or not np.issubdtype(stored.dtype, np.integer):
        raise ValueError(f"{path}: expected format_version as a 0-d integer array, got shape {stored.shape} "
                         f"{stored.dtype}; not a file written by dove_ref.oracle export")
    version = int(stored)
    if version != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {version}, this dove_ref reads {FORMAT_VERSION}; "
                         "re-export it with this version")
    expected = {k[len(EXPECTED_PREFIX):]: v for k, v in arrays.items() if k.startswith(EXPECTED_PREFIX)}
    case = {k: v for k, v in arrays.items() if not k.startswith(EXPECTED_PREFIX)}
    return case, expected


# --- command line --------------------------------------------------------------------------------------
_R = TypeVar("_R")


def _opened(path: str, what: str, read: Callable[[str], _R]) -> _R:
    # missing, a directory, no permission: say which file, and what it was to be, not only the OS's errno
    try:
        return read(path)
    except OSError as err:
        raise ValueError(f"{path}: cannot be read as {what} ({err.strerror or err})") from err


def load_reference(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(case, expected) of a file written by `export`, fit to check another implementation against: ValueError
    naming the file if it cannot be read (`load`), holds no expected outputs (it would compare nothing and
    pass) or an invalid case (`check_case`: the outputs of an invalid case are no reference)."""
    case, expected = _opened(str(path), "an oracle case file", load)
    if not expected:
        raise ValueError(f"{path}: no {EXPECTED_PREFIX}* keys, nothing to compare; write it with export")
    try:
        check_case(case)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err
    return case, expected


def _patterns(text: str) -> list[str]:
    """--only's value: comma-separated key patterns, none empty."""
    patterns = [pattern.strip() for pattern in text.split(",")]
    if not all(patterns):
        raise argparse.ArgumentTypeError(f"expected comma-separated key patterns such as eta,dJ/*, got {text!r}")
    return patterns


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m dove_ref.oracle export|check|verify|golden|keys` (see `--help`); returns the exit status."""
    from dove_ref import oracle  # when called: dove_ref.oracle imports this module

    parser = argparse.ArgumentParser(prog="python -m dove_ref.oracle", description=oracle.__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = export_parser = sub.add_parser("export", help="write one random case with its expected outputs to an .npz")
    p.add_argument("--seed", type=seed_int, required=True, help="an integer >= 0")
    p.add_argument("--out", required=True, help="output .npz path (its directory must exist)")
    for name, default in (("n", 3), ("m", 2), ("M", 3), ("B", 4), ("T", 3), ("batch", 5)):
        p.add_argument(f"--{name}", type=positive_int, default=default, help=f"(default {default})")
    p.add_argument("--hidden", type=parse_widths, default=(8,),
                   help="hidden widths, comma-separated; '' for none (default 8)")
    p.add_argument("--activation", default="tanh", choices=sorted(ACTIVATIONS), help="(default tanh)")
    for name in ("gamma", "beta", "eps_sigma", "squash_penalty"):  # the edge cases: beta 0, gamma 0, ...
        p.add_argument(f"--{name}", type=float, default=None, help="(default: drawn from the seed)")
    p = sub.add_parser("check", help="compare outputs saved by another implementation with a case's expected")
    p.add_argument("case", help="a file written by export")
    p.add_argument("theirs", help="an .npz holding the output keys (eta, mu, ..., dJ/s0, ...)")
    p.add_argument("--rtol", type=tolerance, default=1e-10, help="a finite number >= 0 (default 1e-10)")
    p.add_argument("--atol", type=tolerance, default=0.0, help="a finite number >= 0 (default 0)")
    p.add_argument("--only", type=_patterns, default=None, metavar="KEYS",
                   help="compare only these keys, comma-separated fnmatch patterns (eta,mu,sigma,ucb,J,dJ/*)")
    p = sub.add_parser("verify", help="recompute exported files with this dove_ref and compare")
    p.add_argument("files", nargs="+")
    p.add_argument("--rtol", type=tolerance, default=1e-13, help="a finite number >= 0 (default 1e-13)")
    p = sub.add_parser("golden", help="regenerate the golden files")
    p.add_argument("directory", nargs="?", default=None,
                   help="where to write them, created if need be (default: the checkout's tests/golden, beside "
                        "dove_ref, if there is one)")
    sub.add_parser("keys", help="print the case and output keys as markdown tables")
    args = parser.parse_args(argv)

    if args.command == "export":
        try:
            case = oracle.random_case(args.seed, n=args.n, m=args.m, M=args.M, B=args.B, T=args.T,
                                      hidden=args.hidden, activation=args.activation, batch=args.batch,
                                      gamma=args.gamma, beta=args.beta, eps_sigma=args.eps_sigma,
                                      squash_penalty=args.squash_penalty)
        except ValueError as err:  # a scalar out of its range (beta < 0, gamma >= 1, ...): check_case names it
            problems = str(err).split("\n  ")[1:]  # "invalid oracle case:\n  gamma: expected ..." per key
            export_parser.error("; ".join(f"argument --{p}" for p in problems))
        try:
            export(args.out, case)
        except OSError as err:  # no such directory, a directory, no permission: a wrong option, like the others
            export_parser.error(f"argument --out: cannot write {args.out!r}: {err.strerror or err}")
        print(f"wrote {args.out}: {len(case)} case keys, {len(oracle.output_keys(case))} expected outputs, "
              f"format_version {oracle.FORMAT_VERSION}")
        return 0
    if args.command == "check":
        try:
            case, expected = load_reference(args.case)
            if args.only is not None:
                try:
                    expected = select(expected, args.only)
                except ValueError as err:
                    raise ValueError(f"--only{str(err).removeprefix('keys')}") from err
            theirs = _opened(args.theirs, "an .npz of output keys", load_npz)
            if any(key.startswith(EXPECTED_PREFIX) for key in theirs):
                raise ValueError(f"{args.theirs} holds {EXPECTED_PREFIX}* keys: an exported case, not an "
                                 "implementation's outputs; expected a file of the output keys (eta, mu, ...)")
        except (OSError, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        try:
            compare(expected, theirs, rtol=args.rtol, atol=args.atol)
        except AssertionError as err:
            print(f"{args.theirs} does not match {args.case}:\n{err}")
            return 1
        worst = max(discrepancies(expected, theirs).values(), key=lambda r: r.max_rel)
        which = "all " if args.only is None else ""
        print(f"OK: {which}{len(expected)} keys match (worst: {worst.key}, max rel err {worst.max_rel:.2e})")
        return 0
    if args.command == "verify":
        status = 0
        for path in args.files:
            try:
                case, expected = load_reference(path)
                try:
                    actual = oracle.evaluate(case)
                except ValueError as err:  # load_reference checked the case; a training function's own check
                    raise ValueError(f"{path}: {err}") from err
            except (OSError, ValueError) as err:
                print(f"error: {err}", file=sys.stderr)
                status = 2
                continue
            problems = []
            try:
                compare({k: v for k, v in expected.items() if k in actual}, actual, rtol=args.rtol)
            except AssertionError as err:
                problems.append(str(err))
            # OK means every output was verified, and every stored one recomputed
            for what, keys in (("outputs not stored in the file", [k for k in actual if k not in expected]),
                               ("stored outputs that evaluate does not compute", [k for k in expected
                                                                                 if k not in actual])):
                if keys:
                    problems.append(f"{what} ({len(keys)}): " + ", ".join(keys))
            print(f"FAIL: {path}\n" + "\n\n".join(problems) if problems else f"OK: {path}")
            status = max(status, 1 if problems else 0)
        return status
    if args.command == "golden":
        directory = GOLDEN_DIR if args.directory is None else Path(args.directory)
        if args.directory is None and not directory.is_dir():  # an installed dove_ref: no checkout to write into
            parser.error(f"golden: no {directory} (dove_ref is not run from a checkout); name a directory")
        if any(p.exists() and not p.is_dir() for p in (directory, *directory.parents)):
            parser.error(f"golden: {directory}: a file is in the way of the directory")
        for path in oracle.write_golden(directory):
            print(f"wrote {path} ({path.stat().st_size} bytes)")
        return 0
    print(f"Case keys\n\n{oracle.key_table(oracle.CASE_KEYS)}\n\nOutput keys\n\n{oracle.key_table(oracle.OUTPUT_KEYS)}")
    return 0
