"""DOVE on the pymunk hopper (a planar stand-in for MuJoCo's Hopper, paper section 7.2).

Reward is forward velocity + healthy bonus - control cost, 1000 steps an episode, no early termination.

    python examples/hopper.py                  # DOVE, seed 0
    python examples/hopper.py --variant dve    # greedy value (beta 0); --variant single: M = 1
    python examples/hopper.py --episodes 10 --resume --out runs/hopper-dove-seed0   # continue a run
"""

from dove_ref.runs import main
from dove_ref.tasks import TASKS

if __name__ == "__main__":
    main(TASKS["hopper"])
