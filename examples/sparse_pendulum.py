"""DOVE on the sparse pendulum (paper section 7.1, Figure 1): optimism finds a sparse reward from rest.

The pendulum starts at rest hanging down and the initial policy produces no visible motion; reward is 1
only within 15 degrees of upright. There is no random exploration: the policy is deterministic, so any
swing comes from optimism in the face of the ensemble's uncertainty.

    python examples/sparse_pendulum.py                  # DOVE, seed 0
    python examples/sparse_pendulum.py --variant dve    # DVE: the same ensemble with a greedy value (beta 0)
    python examples/sparse_pendulum.py --seed 3 --plot  # Figure 1's panels as PNG files
    python examples/sparse_pendulum.py --help           # every Config field is a flag
"""

from dove_ref.runs import main
from dove_ref.tasks import TASKS

if __name__ == "__main__":
    main(TASKS["sparse_pendulum"])
