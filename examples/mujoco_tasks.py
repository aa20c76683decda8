"""DOVE on MuJoCo's Reacher-v5, Hopper-v5 or HalfCheetah-v5 (the paper's benchmark tasks, section 7.2).

Needs the optional extra: pip install -e ".[mujoco]". (Not named mujoco.py: a script's directory comes
first on sys.path, and a file of that name would shadow the mujoco package that gymnasium imports.)

    python examples/mujoco_tasks.py reacher_mujoco                # 100 episodes of Reacher-v5 (5,000 steps)
    python examples/mujoco_tasks.py hopper_mujoco --episodes 20
    python examples/mujoco_tasks.py half_cheetah_mujoco --variant dve
"""

import sys

from dove_ref.runs import main
from dove_ref.tasks import TASKS

MUJOCO_TASKS = [name for name, task in TASKS.items() if not task.env_id.startswith("dove_envs/")]  # gymnasium's

if __name__ == "__main__":
    usage = f"usage: python examples/mujoco_tasks.py {{{','.join(MUJOCO_TASKS)}}} [flags]"
    if sys.argv[1:2] in (["-h"], ["--help"]):
        print(f"{usage}\n\n{__doc__}flags: python examples/mujoco_tasks.py TASK --help")
        sys.exit(0)
    if len(sys.argv) < 2 or sys.argv[1] not in MUJOCO_TASKS:
        given = f"unknown task {sys.argv[1]!r}" if len(sys.argv) > 1 else "a task is needed"
        print(f"{usage}\nmujoco_tasks.py: error: {given}; expected one of {', '.join(MUJOCO_TASKS)}", file=sys.stderr)
        sys.exit(2)  # a usage error, as argparse's
    main(TASKS[sys.argv[1]], sys.argv[2:], prog=f"mujoco_tasks.py {sys.argv[1]}")
