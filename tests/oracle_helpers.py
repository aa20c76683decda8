"""The oracle tests' shared pieces: `small_case` (also used by test_oracle_use.py) and the README's oracle
section (`oracle_doc`, and `flat_oracle_doc` for phrases across line breaks)."""

from __future__ import annotations

from dove_ref import oracle
from tests.builders import ROOT


def small_case(seed: int = 0, **kwargs) -> oracle.Case:
    sizes = {"n": 3, "m": 2, "M": 3, "B": 4, "T": 2, "hidden": (5,), "activation": "tanh", "batch": 3}
    return oracle.random_case(seed, **{**sizes, **kwargs})


def oracle_doc() -> str:
    readme = (ROOT / "README.md").read_text()
    assert "## Use as an oracle" in readme, "the README has no section 'Use as an oracle'"
    return readme.split("## Use as an oracle", 1)[1].split("\n## ", 1)[0]


def flat_oracle_doc() -> str:
    """The oracle section with every run of whitespace as one space (phrases across line breaks)."""
    return " ".join(oracle_doc().split())
