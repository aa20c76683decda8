"""The paper's first claim, seeded: from rest, optimism (DOVE) finds the sparse pendulum's reward that
the greedy value (DVE, beta = 0) misses, with the default Config (README, "What it does").

Both runs are the example script in a subprocess with one BLAS thread, as the README's sweep ran them,
so the numbers are the ones measured there, bit for bit.
"""

import json
import os
import subprocess
import sys

from tests.builders import ROOT

SEED, EPISODES = 1, 3  # README: seed 1's DOVE run reaches the goal in episode 3, its DVE run never in 25


def test_dove_finds_the_sparse_reward_from_rest_and_dve_does_not(tmp_path):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    procs = {
        variant: subprocess.Popen(
            [sys.executable, str(ROOT / "examples" / "sparse_pendulum.py"), "--variant", variant, "--seed",
             str(SEED), "--episodes", str(EPISODES), "--out", str(tmp_path / variant), "--quiet"],
            env=env, cwd=tmp_path,
        )
        for variant in ("dove", "dve")
    }
    for variant, proc in procs.items():
        assert proc.wait(timeout=900) == 0, variant
    dove = json.loads((tmp_path / "dove" / "summary.json").read_text())
    dve = json.loads((tmp_path / "dve" / "summary.json").read_text())
    assert dove["first_reward_episode"] is not None and dove["first_reward_episode"] <= EPISODES, dove
    assert max(dove["goal_steps"]) > 0
    assert dve["first_reward_episode"] is None and max(dve["goal_steps"]) == 0, dve
