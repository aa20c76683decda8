"""Comparing outputs with the oracle's: the worst entry per key, as a table, and `compare`'s verdict.

Works on any two mappings of key -> array (an `evaluate` output and another implementation's), so it
knows nothing of the contract's keys. `dove_ref.oracle` re-exports every name here.

    compare(expected, actual, rtol=1e-10)          # AssertionError: a table of the worst mismatches
    compare(expected, actual, keys=["eta", "dJ/*"])  # only these keys (fnmatch patterns): a partial implementation
    rows = discrepancies(expected, actual)         # key -> Discrepancy, the worst entry of that key
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from fnmatch import fnmatchcase
from typing import NamedTuple

import numpy as np

from dove_ref.checks import is_real

__all__ = ["Discrepancy", "compare", "discrepancies", "format_table", "select"]


class Discrepancy(NamedTuple):
    """The worst entry of one key: max |actual - expected|, that relative to max |expected|, where."""

    key: str
    shape: tuple[int, ...]
    max_abs: float
    max_rel: float
    scale: float
    index: tuple[int, ...]
    expected: object
    actual: object


def _check_mappings(expected: object, actual: object, where: str) -> None:
    # a list or None would fail as every key missing, or in a TypeError of `in`: name the argument instead
    for name, arg in (("expected", expected), ("actual", actual)):
        if not isinstance(arg, Mapping):
            raise ValueError(f"{where} {name}: expected a mapping of output keys to arrays (a dict, or an np.load of "
                             f"an .npz), got {type(arg).__name__}")


def select(expected: Mapping[str, np.ndarray], keys: Iterable[str]) -> dict[str, np.ndarray]:
    """The entries of `expected` whose key matches one of `keys`, fnmatch patterns such as "eta" or "dJ/*".

    ValueError if a pattern matches no key (a typo would otherwise compare nothing and pass)."""
    if not isinstance(expected, Mapping):
        raise ValueError(f"select expected: expected a mapping of output keys to arrays, got {type(expected).__name__}")
    # a bare "dJ/*" would be taken letter by letter
    patterns = list(keys) if isinstance(keys, Iterable) and not isinstance(keys, str) else []
    if not patterns or not all(isinstance(p, str) for p in patterns):
        raise ValueError(f"keys: expected a non-empty list of key patterns such as ['eta', 'dJ/*'], got {keys!r}")
    unmatched = [p for p in patterns if not any(fnmatchcase(key, p) for key in expected)]
    if unmatched:
        raise ValueError(f"keys: no key of expected matches {', '.join(map(repr, unmatched))} "
                         f"(its keys: {', '.join(expected)})")
    return {key: value for key, value in expected.items() if any(fnmatchcase(key, p) for p in patterns)}


def discrepancies(expected: Mapping[str, np.ndarray], actual: Mapping[str, object]) -> dict[str, Discrepancy]:
    """Per key present in both with equal shape and dtype: the worst entry (see `compare` for the metric)."""
    _check_mappings(expected, actual, "discrepancies")
    rows = {}
    for key, exp in expected.items():
        if key not in actual:
            continue
        exp, act = np.asarray(exp), np.asarray(actual[key])
        if exp.shape != act.shape or exp.dtype != act.dtype:
            continue
        if exp.dtype.kind not in "fiub":  # strings: equal or not
            err = np.where(exp == act, 0.0, np.inf)
            scale = 1.0
        else:
            e, a = exp.astype(np.float64), act.astype(np.float64)
            finite = np.isfinite(e)
            with np.errstate(invalid="ignore", over="ignore"):
                err = np.abs(a - e)
            # a non-finite expected entry is matched only exactly (same inf, NaN for NaN): an inf in the scale
            # would make the whole key's tolerance infinite
            exact = (a == e) | (np.isnan(e) & np.isnan(a))
            err = np.where(finite, np.where(np.isnan(err), np.inf, err), np.where(exact, 0.0, np.inf))
            scale = float(np.max(np.abs(e), where=finite, initial=0.0))
        if err.size == 0:
            rows[key] = Discrepancy(key, exp.shape, 0.0, 0.0, 0.0, (), None, None)
            continue
        index = tuple(int(i) for i in np.unravel_index(int(np.argmax(err)), err.shape))
        worst = float(err[index])
        rel = worst / scale if scale > 0 else (0.0 if worst == 0 else np.inf)
        rows[key] = Discrepancy(key, exp.shape, worst, rel, scale, index, exp[index].item(), act[index].item())
    return rows


def _fmt(x: object) -> str:
    return f"{x:.17g}" if isinstance(x, float) else str(x)


def format_table(rows: Sequence[Discrepancy]) -> str:
    """The rows as an aligned text table: key, shape, max abs err, max rel err, index, expected, actual."""
    header = ("key", "shape", "max abs err", "max rel err", "index", "expected", "actual")
    body = [(r.key, str(r.shape), f"{r.max_abs:.3e}", f"{r.max_rel:.3e}", str(r.index), _fmt(r.expected),
             _fmt(r.actual)) for r in rows]
    widths = [max(len(line[j]) for line in (header, *body)) for j in range(len(header))]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(line, widths)).rstrip() for line in (header, *body))


def compare(
    expected: Mapping[str, np.ndarray], actual: Mapping[str, object], *, rtol: float = 1e-10, atol: float = 0.0,
    keys: Iterable[str] | None = None,
) -> None:
    """Raise AssertionError unless every key of `expected` is in `actual` and matches.

    A key matches if its shape and dtype are equal (float64 for evaluate's outputs: an implementation in
    float32, or JAX without x64, casts its outputs to float64 first) and max |actual - expected| <= atol +
    rtol * max |expected| over the finite entries of expected (the error relative to the key's scale, so an
    entry that is ~0 by cancellation does not fail on rounding). A non-finite entry of expected must be
    matched exactly: the same infinity, and NaN matches NaN; NaN or inf where a number is expected fails.
    The message is a table of the worst entry of each failing key, worst first, followed by missing keys
    and shape and dtype mismatches by name. Keys of `actual` not in `expected` are ignored. `keys` (fnmatch
    patterns, see `select`) compares only the keys of `expected` that match, for an implementation of some of
    the outputs. An expected key that is all 0 (dP/* at squash_penalty 0) has scale 0: it matches only an
    exact 0, unless atol > 0. ValueError unless rtol and atol are finite numbers >= 0, and unless both
    arguments are mappings.
    """
    _check_mappings(expected, actual, "compare")
    if keys is not None:
        expected = select(expected, keys)
    for name, tol in (("rtol", rtol), ("atol", atol)):  # a NaN or negative one would fail every key, even equal ones
        if not (is_real(tol) and 0.0 <= tol < np.inf):
            raise ValueError(f"compare: expected {name} to be a finite number >= 0, got {tol!r}")
    missing = [key for key in expected if key not in actual]
    shapes, dtypes = [], []
    for key, exp in expected.items():
        if key in actual:
            exp, act = np.asarray(exp), np.asarray(actual[key])
            if exp.shape != act.shape:
                shapes.append(f"  {key}: expected shape {exp.shape}, got {act.shape}")
            elif exp.dtype != act.dtype:
                dtypes.append(f"  {key}: expected dtype {exp.dtype}, got {act.dtype}")
    rows = discrepancies(expected, actual)
    failing = sorted(
        (r for r in rows.values() if not r.max_abs <= atol + rtol * r.scale),
        key=lambda r: -r.max_rel,
    )
    if not (missing or shapes or dtypes or failing):
        return
    bad = len(failing) + len(missing) + len(shapes) + len(dtypes)
    lines = [f"oracle mismatch: {bad} of {len(expected)} keys differ "
             f"(a key passes if max|actual - expected| <= atol + rtol * max|expected|, rtol={rtol:g}, atol={atol:g})"]
    if failing:
        lines += ["", format_table(failing)]
    if missing:
        lines += ["", f"missing keys ({len(missing)}): " + ", ".join(missing)]
    if shapes:
        lines += ["", f"shape mismatches ({len(shapes)}):", *shapes]
    if dtypes:
        lines += ["", f"dtype mismatches ({len(dtypes)}):", *dtypes]
    if len(failing) == len(expected) > 1:  # every key present and of its shape, none near: more often two cases
        lines += ["", "every key differs: were these outputs computed from this case (its seed and sizes)?"]
    raise AssertionError("\n".join(lines))
