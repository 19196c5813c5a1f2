"""The single-file examples run as written (smoke runs with tiny budgets)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_cleanrl_style_ppo_runs_and_logs_whole_episodes(tmp_path, monkeypatch):
    ppo = load("ppo_cleanrl")
    monkeypatch.setattr(sys, "argv", ["ppo_cleanrl.py", "--total-timesteps", "512", "--num-envs", "2",
                                      "--num-steps", "256", "--update-epochs", "1", "--log-dir", str(tmp_path)])
    out = ppo.main()
    assert out["global_step"] == 512
    # 100 agent steps per 0.5 s rise at agent_dt = 5 ms, plus one autoreset step: 2 whole episodes per env
    assert out["episodes"] == 4
    assert all(math.isfinite(r) and r < 0 for r in out["returns"])
    assert list(tmp_path.glob("*/events.out.tfevents.*")), "no TensorBoard log written"


@pytest.mark.parametrize("mode", ["direct", "residual"])
def test_cleanrl_style_ppo_takes_the_action_mode(tmp_path, monkeypatch, mode):
    ppo = load("ppo_cleanrl")
    monkeypatch.setattr(sys, "argv", ["ppo_cleanrl.py", "--total-timesteps", "128", "--num-envs", "1",
                                      "--num-steps", "128", "--update-epochs", "1", "--action-mode", mode,
                                      "--log-dir", str(tmp_path)])
    assert ppo.main()["episodes"] == 1
