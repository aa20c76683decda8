"""Several seeds and variants of one task in one command (see dove_ref/sweep.py for every flag).

    python examples/sweep.py sparse_pendulum --seeds 0 1 2 3 4 --plot   # DOVE, DVE and single, a process per core
    python examples/sweep.py hopper --variants dove dve --ray auto        # on a Ray cluster
"""

from dove_ref.sweep import main

if __name__ == "__main__":
    main()
