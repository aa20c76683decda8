"""examples/random_baseline.py's command line and the flag readers it shares (its runs are tested in
tests/test_example_scripts.py)."""

from __future__ import annotations

import numpy as np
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


@pytest.mark.parametrize(("argv", "message"), [
    (["--seeds", "1", "0", "1"], "--seeds: 1 given more than once; expected each once"),
    (["--episodes", "1", "--episodes", "2"], "--episodes given twice"),
    (["--policy", "still", "--policy", "random"], "--policy given twice"),
    (["--epi", "1"], "unrecognized arguments: --epi 1"),
])
def test_a_flag_or_seed_given_twice_and_an_abbreviated_flag_are_argparse_errors(argv, message, capsys):
    """argparse kept the last use of a flag and took --epi for --episodes; a seed given twice ran twice."""
    with pytest.raises(SystemExit) as exit_:
        load_example("random_baseline").main(["sparse_pendulum", *argv])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_the_last_tenth_mean_is_over_the_last_tenth_of_the_episodes(capsys):
    baseline = load_example("random_baseline")
    baseline.main(["sparse_pendulum", "--episodes", "20", "--seeds", "0"])
    returns = baseline.baseline_returns("sparse_pendulum", 20, 0)
    line = capsys.readouterr().out.strip()
    assert line.endswith(f" mean_return={np.mean(returns):.3f} mean_return_last_tenth={np.mean(returns[-2:]):.3f}")


def test_the_random_baseline_gives_the_same_returns_for_the_same_seed():
    baseline = load_example("random_baseline")
    assert baseline.baseline_returns("sparse_pendulum", 2, 3) == baseline.baseline_returns("sparse_pendulum", 2, 3)


def test_seeds_do_not_share_their_episodes_start_states():
    """Reset seeds seed + episode would give seed 0's second episode seed 1's first start; the hopper's start is
    random and `still` deterministic, so equal starts would give equal returns."""
    baseline = load_example("random_baseline")
    second_of_seed_0 = baseline.baseline_returns("hopper", 2, 0, "still")[1]
    assert second_of_seed_0 != baseline.baseline_returns("hopper", 1, 1, "still")[0]


def test_an_env_with_a_nan_reward_stops_the_baseline_with_its_message():
    # it printed mean_return=nan and exited 0
    from tests.bad_env import ENV_ID

    baseline = load_example("random_baseline")
    with pytest.raises(SystemExit, match=r"^# failed: seed 0, episode 2, step 1: env.step: reward: expected finite"):
        baseline.main([ENV_ID, "--episodes", "3"])
