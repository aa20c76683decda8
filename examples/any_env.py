"""DOVE on any gymnasium env with Box observation and action spaces: the same agent, flags and run files.

    python examples/any_env.py Pendulum-v1 --episodes 10
    python examples/any_env.py MountainCarContinuous-v0 --T 25 --plot
    python examples/any_env.py my_package.envs:MyEnv-v0      # imports my_package.envs, which registers MyEnv-v0
    python examples/any_env.py Pendulum-v1 --help            # every Config field is a flag, with its default

The first argument is a gymnasium env id, or a task of dove_ref.tasks by name (sparse_pendulum, hopper, ...).
An env id runs with the Config defaults, which are ours and were chosen on the sparse pendulum, not on that
env. An env without a time limit needs --N. Before anything runs, an env that DOVE cannot drive is a usage
error: Discrete spaces, an action Box with an infinite bound, or an env id that gymnasium does not know. Such a
run draws no maps and its last line gives the last return; its goal steps count the steps whose info has a
true "in_goal", if the env gives one (else 0).
"""

import sys

from dove_ref.flags import named_task
from dove_ref.runs import main
from dove_ref.tasks import get_task

if __name__ == "__main__":
    task, argv, prog = named_task(sys.argv[1:], "any_env.py", "ENV_ID", get_task, __doc__,
                                  missing="an env id is needed (--help says more)")
    main(task, argv, prog=prog)
