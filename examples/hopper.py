"""DOVE on the pymunk hopper (a planar stand-in for MuJoCo's Hopper, paper section 7.2).

Reward is forward velocity + healthy bonus - control cost (Hopper-v5's; the task `hopper`), or with
`--reward mbbl` MBBL's, the benchmark the paper compares with: forward velocity - 3 (z - 1.3)^2
- 0.1 |a|^2 + 1 (the task `hopper_mbbl`). 1000 steps an episode, no early termination.

    python examples/hopper.py                  # DOVE, seed 0
    python examples/hopper.py --variant dve    # greedy value (beta 0); --variant single: M = 1
    python examples/hopper.py --reward mbbl    # MBBL's reward; runs/hopper_mbbl-dove-seed0
    python examples/hopper.py --episodes 10 --resume --out runs/hopper-dove-seed0   # continue a run
"""

import argparse

from dove_ref.runs import main
from dove_ref.tasks import TASKS

REWARDS = {"v5": "hopper", "mbbl": "hopper_mbbl"}

if __name__ == "__main__":
    choice = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    choice.add_argument("--reward", choices=sorted(REWARDS), default="v5",
                        help="Hopper-v5's reward (v5, the default; task hopper) or MBBL's (task hopper_mbbl)")
    known, _ = choice.parse_known_args()
    main(TASKS[REWARDS[known.reward]], parents=[choice])
