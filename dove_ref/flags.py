"""Command-line values: how each Config field is read and described, one implementation for the run
scripts' `--FIELD VALUE` and a sweep's `--set FIELD=VALUE`.

    widths       comma-separated integers, 128,128; an empty value ('') for no hidden layers
    booleans     true or false (any case)
    N            an integer, or none (the env's time limit)
    activations  one of mlp.ACTIVATIONS
    numbers      by the field's type (int or float; inf where the field allows it)

Every reader raises argparse.ArgumentTypeError with what was wrong and what was expected, so that
argparse prints that message instead of the reader's name. `named_task` reads the first argument of the
scripts that take a task or env id before their flags (any_env.py, mujoco_tasks.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from dove_ref.config import Config, field_docs
from dove_ref.mlp import ACTIVATIONS

if TYPE_CHECKING:
    from dove_ref.tasks import Task

_DEFAULTS = Config()  # the type of a field's value, whatever a task's default is


class Once(argparse.Action):
    """Store a flag's value (or a list flag's values), refusing the flag a second time: argparse would keep
    only the last use's, so `--set B=2 --set T=3` would silently drop B=2, and `--T 3 --T 4` T=3."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault("_flags_given", set())
        if self.dest in given:
            hint = f"; give all its values after one {option_string}" if self.nargs is not None else ""
            parser.error(f"{option_string} given twice{hint}")
        given.add(self.dest)
        setattr(namespace, self.dest, values)


def check_unique(name: str, values: list) -> None:
    """ValueError naming the values that list flag --name was given more than once (`--seeds 0 0`)."""
    repeated = sorted({str(v) for v in values if values.count(v) > 1})
    if repeated:
        raise ValueError(f"--{name}: {', '.join(repeated)} given more than once; expected each once")


def _digits(text: str) -> int | None:
    # the integer that `text` spells in ASCII digits, else None ('²' and '٣' are digits to str.isdigit)
    text = text.strip()
    return int(text) if text.isascii() and text.isdigit() else None


def parse_widths(text: str) -> tuple[int, ...]:
    """Hidden widths: '128,128' -> (128, 128), '' -> () (no hidden layers)."""
    if not text.strip():
        return ()
    widths = [_digits(part) for part in text.split(",")]
    if None in widths:  # '128,,64' is a typo, not (128, 64)
        raise argparse.ArgumentTypeError(
            f"expected hidden widths as comma-separated integers such as 128,128 ('' for none), got {text!r}")
    if any(width < 1 for width in widths):
        raise argparse.ArgumentTypeError(f"expected hidden widths >= 1 such as 128,128, got {text!r}")
    return tuple(widths)


def parse_bool(text: str) -> bool:
    # argparse's type=bool would read "False" as True
    if text.lower() not in ("true", "false"):
        raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")
    return text.lower() == "true"


def _integer(text: str) -> int | None:
    # `_digits` with a sign, so that a negative value reaches the field's range check, which names the field
    text = text.strip()
    magnitude = _digits(text[1:] if text.startswith("-") else text)  # int() would take '1_0' and '٣' too
    return None if magnitude is None else -magnitude if text.startswith("-") else magnitude


def parse_int(text: str) -> int:
    value = _integer(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    return value


def parse_optional_int(text: str) -> int | None:
    """An integer, or none (Config.N: the env's time limit)."""
    if text.lower() == "none":
        return None
    value = _integer(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"expected an integer or none, got {text!r}")
    return value


def parse_float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def tolerance(text: str) -> float:
    """A finite number >= 0 (the oracle's --rtol and --atol)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value < float("inf"):  # also NaN
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (episodes, workers, threads)."""
    value = _digits(text)
    if value is None or value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def seed_int(text: str) -> int:
    """A seed: an integer >= 0 (gymnasium refuses negative seeds; np.random.SeedSequence too)."""
    value = _digits(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"expected a seed, an integer >= 0, got {text!r}")
    return value


def directory(text: str) -> Path:
    """A directory to write (--out): not '', which would mean the current directory, the repository's own."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a directory, got {text!r} (give '.' for the current one)")
    return Path(text)


def flag_type(name: str) -> Callable[[str], object]:
    """How Config field `name` is read from the command line (module docstring)."""
    default = getattr(_DEFAULTS, name)
    if isinstance(default, tuple):
        return parse_widths
    if isinstance(default, bool):
        return parse_bool
    if default is None:
        return parse_optional_int
    if isinstance(default, int):
        return parse_int
    if isinstance(default, float):
        return parse_float
    return str


def show(value: object) -> str:
    """A field's value as it is typed on the command line (widths 128,128, booleans true, None none)."""
    if isinstance(value, tuple):
        return ",".join(map(str, value)) if value else "''"
    if isinstance(value, bool):
        return str(value).lower()
    return "none" if value is None else str(value)


def add_config_flags(parser: argparse.ArgumentParser, defaults: Config, skip: tuple[str, ...] = ()) -> None:
    """One `--FIELD` per Config field (but `skip`), with the field's docstring, format and default."""
    docs = field_docs()
    for field in dataclasses.fields(Config):
        if field.name in skip:
            continue
        default, reader = getattr(defaults, field.name), flag_type(field.name)
        doc = docs[field.name].replace("%", "%%")  # argparse formats help strings with %
        extra: dict = {"type": reader, "default": argparse.SUPPRESS,  # absent: not in the Namespace (`--N none` is)
                       "action": Once}
        if reader is parse_widths:
            extra["metavar"], doc = "W,W", f"{doc} Comma-separated widths such as 128,128; '' for none."
        elif reader is parse_bool:
            extra["metavar"] = "{true,false}"
        elif reader is parse_optional_int:
            extra["metavar"] = "{N,none}"
        elif field.name.endswith("_activation"):
            extra["choices"] = sorted(ACTIVATIONS)
        parser.add_argument(f"--{field.name}", help=f"{doc} (default {show(default)})", **extra)


def parse_field(name: str, text: str) -> object:
    """`text` read as Config field `name`, a ValueError naming the field if it cannot be."""
    try:
        value = flag_type(name)(text)
    except argparse.ArgumentTypeError as err:
        raise ValueError(f"--set {name}={text}: {err}") from None
    if name.endswith("_activation") and value not in ACTIVATIONS:
        raise ValueError(f"--set {name}={text}: expected one of {sorted(ACTIVATIONS)}")
    return value


def named_task(argv: list[str], script: str, what: str, find: Callable[[str], Task], doc: str, missing: str,
               usage: str | None = None) -> tuple[Task, list[str], str]:
    """(task, the flags after it, the prog of its usage line) for `python examples/SCRIPT WHAT [flags]`
    (any_env.py, mujoco_tasks.py): `find` gives the Task that argv[0] names, or a ValueError saying why not;
    that, or no argv[0] (`missing` says what is needed), is a usage error on stderr. -h alone prints `doc`."""
    usage = usage or f"usage: python examples/{script} {what} [flags]"
    if argv[:1] in (["-h"], ["--help"]):
        print(f"{usage}\n\n{doc}flags: python examples/{script} {what} --help")
        raise SystemExit(0)
    try:
        if not argv:
            raise ValueError(missing)
        task = find(argv[0])
    except ValueError as err:
        print(f"{usage}\n{script}: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None  # a usage error, as argparse's
    return task, argv[1:], f"{script} {argv[0]}"
