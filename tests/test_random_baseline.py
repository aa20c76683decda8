"""examples/random_baseline.py's command line and the flag readers it shares (its runs are tested in
tests/test_runs.py)."""

from __future__ import annotations

import pytest

from dove_ref.flags import positive_int, seed_int
from tests.builders import load_example


@pytest.mark.parametrize("value", ["-1", "x", "1.5", "²"])
def test_a_seed_that_is_not_an_integer_at_least_zero_is_an_argparse_error(value, capsys):
    """A negative seed used to reach gymnasium, whose 'Seed must be greater or equal to zero' was a traceback."""
    baseline = load_example("random_baseline")
    with pytest.raises(SystemExit) as exit_:
        baseline.main(["sparse_pendulum", "--episodes", "1", "--seeds", value, "0"])
    assert exit_.value.code == 2
    assert f"argument --seeds: expected a seed, an integer >= 0, got '{value}'" in capsys.readouterr().err
    assert seed_int("0") == 0 and seed_int(" 7") == 7 and positive_int("3") == 3
