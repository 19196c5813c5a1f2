"""orv_gym.precompile: after it, a new process makes and steps an env without compiling anything."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

PROBE = r"""
import gymnasium as gym, numpy as np, orv_gym
from orv_gym._compile_note import cache_is_cold
from orv_gym.envs import kernel as K
from orv_gym.integrate.fast import METHODS
from orv_gym.versions import VERSIONS
code = METHODS.index(VERSIONS["v1"].solver_method)
cold = cache_is_cold(code)
env = gym.make("orv_gym/ORVArm-v1", action_mode="residual")
env.reset(seed=0)
env.step(np.zeros(env.action_space.shape, dtype=np.float32))
stats = K.KERNELS[code].env_step.stats
print(cold, sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""


def test_after_precompile_a_new_process_loads_the_step_kernel_from_the_cache():
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # the checkout's own cache
    done = subprocess.run([sys.executable, "-m", "orv_gym.precompile", "--versions", "v1", "--no-vector",
                           "--no-simulate"], cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert "compiled (or loaded)" in done.stdout
    probe = subprocess.run([sys.executable, "-c", PROBE], cwd=REPO, env=env, capture_output=True, text=True,
                           timeout=300)
    assert probe.returncode == 0, probe.stderr
    cold, hits, misses = probe.stdout.split()
    assert cold == "False" and int(hits) == 1 and int(misses) == 0, probe.stdout


def test_unknown_versions_are_refused():
    from orv_gym import precompile

    with pytest.raises(SystemExit):
        precompile.main(["--versions", "v9"])
