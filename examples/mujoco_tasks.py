"""DOVE on MuJoCo's Reacher-v5, Hopper-v5 or HalfCheetah-v5 (the paper's benchmark tasks, section 7.2).

Needs the optional extra: pip install -e ".[mujoco]". (Not named mujoco.py: a script's directory comes
first on sys.path, and a file of that name would shadow the mujoco package that gymnasium imports.)

    python examples/mujoco_tasks.py reacher_mujoco                # 100 episodes of Reacher-v5 (5,000 steps)
    python examples/mujoco_tasks.py hopper_mujoco --episodes 20
    python examples/mujoco_tasks.py half_cheetah_mujoco --variant dve
"""

import sys

from dove_ref.flags import named_task
from dove_ref.runs import main
from dove_ref.tasks import TASKS, Task

MUJOCO_TASKS = [name for name, task in TASKS.items() if not task.env_id.startswith("dove_envs/")]  # gymnasium's


def mujoco_task(name: str) -> Task:
    if name not in MUJOCO_TASKS:
        raise ValueError(f"unknown task {name!r}; expected one of {', '.join(MUJOCO_TASKS)}")
    return TASKS[name]


if __name__ == "__main__":
    task, argv, prog = named_task(sys.argv[1:], "mujoco_tasks.py", "TASK", mujoco_task, __doc__,
                                  missing=f"a task is needed; expected one of {', '.join(MUJOCO_TASKS)}",
                                  usage=f"usage: python examples/mujoco_tasks.py {{{','.join(MUJOCO_TASKS)}}} [flags]")
    main(task, argv, prog=prog)
