"""DOVE on the sparse mountain car (paper Appendix B): from rest at the valley bottom to the hilltop.

Reward is 1 for every step at x >= 0.45 and there is no termination there, so the agent must learn to
reach the goal and stay. The car starts at rest and the initial policy does not move it.

    python examples/sparse_mountain_car.py                 # DOVE, seed 0
    python examples/sparse_mountain_car.py --variant dve   # greedy value (beta 0); --variant single: M = 1
    python examples/sparse_mountain_car.py --plot          # value and uncertainty over (x, v)
"""

from dove_ref.runs import main
from dove_ref.tasks import TASKS

if __name__ == "__main__":
    main(TASKS["sparse_mountain_car"])
