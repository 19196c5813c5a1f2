"""Per-condition normalization of the tracking reward: a training recipe, not a change of the envs.

The env's reward charges ``reward_tracking`` per rad s of tracking error, the same on every task. Over the
benchmark task the baseline's error spans two orders of magnitude (5.6e-5 rad s on a 22 deg / 1.5 kg rise
that never needs muscle 2, 5e-3 on a heavy 44 deg one; benchmarks/reward_scale.py), so an error that
makes the policy 4x worse than the baseline on an easy rise costs 0.02 of return, while a hard rise moves
it by 0.5: the gradient hardly sees
the easy rises, and a policy that primes on them anyway (docs/learned-control.md) is not corrected.

:class:`BaselineNormalizedTracking` rescales the tracking term of each episode by how well the baseline
can do on that episode's task: the weight becomes ``reward_tracking * iae_scale / best_iae(task)``, where
``best_iae`` is the lowest IAE of the corrected baseline over a k_th sweep on the nominal plant
(:func:`baseline_iae_table`, interpolated in log IAE on a grid over the task ranges), and ``iae_scale`` is
the geometric mean of that table, so that the weight's average in log is the env's. An episode's tracking return
is then ``-reward_tracking * iae_scale * IAE / best_iae``: a ratio to the baseline's best on the task,
which is what the per-condition bound of the results measures. The energy and failure terms are left as
the env computes them. ``clip`` bounds the factor so that no task's weight runs away.

It is a Stable-Baselines3 ``VecEnvWrapper`` and takes the RL Zoo's ``vec_env_wrapper`` hyperparameter
(``orv_gym/hyperparams/ppo.yml``), so ``train.py`` and ``rl_zoo3.train`` read the recipe the same way.
The evaluation (``evaluate.py``, the training's periodic evaluation) always scores the env's own IAE.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from .config import TrainingError

#: the k_th values of the baseline sweep behind the table (the corrected baseline's useful range)
TABLE_KTHS: tuple[float, ...] = (0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0)
#: grid points per task dimension (rise, mass)
TABLE_POINTS = (11, 13)
#: bounds of the per-task factor ``iae_scale / best_iae``
DEFAULT_CLIP = (0.1, 30.0)
#: the env kwargs that are dropped for the table: it is the baseline on the nominal plant
_NOT_NOMINAL = ("randomize", "obs_noise", "faults", "render_mode", "action_mode", "kth", "residual_scale_v")


@dataclass(frozen=True)
class IAETable:
    """The baseline's best IAE (rad s) on a (rise, mass) grid, interpolated bilinearly in log IAE."""

    rises_deg: np.ndarray
    masses_kg: np.ndarray
    best_iae: np.ndarray  # (len(rises), len(masses))
    _log_iae: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_log_iae", np.log(self.best_iae))  # once, not at every lookup

    @property
    def geometric_mean(self) -> float:
        return float(np.exp(np.mean(self._log_iae)))

    def __call__(self, rise_deg: float, mass_kg: float) -> float:
        log_iae = self._log_iae
        r = float(np.clip(rise_deg, self.rises_deg[0], self.rises_deg[-1]))
        m = float(np.clip(mass_kg, self.masses_kg[0], self.masses_kg[-1]))
        i = _cell(self.rises_deg, r)
        j = _cell(self.masses_kg, m)
        tr = _fraction(self.rises_deg, i, r)
        tm = _fraction(self.masses_kg, j, m)
        i1 = min(i + 1, len(self.rises_deg) - 1)  # a fixed rise or mass: one grid point on that axis
        j1 = min(j + 1, len(self.masses_kg) - 1)
        value = ((1 - tr) * (1 - tm) * log_iae[i, j] + tr * (1 - tm) * log_iae[i1, j]
                 + (1 - tr) * tm * log_iae[i, j1] + tr * tm * log_iae[i1, j1])
        return float(np.exp(value))

    def to_json(self) -> dict[str, Any]:
        return {"rises_deg": self.rises_deg.tolist(), "masses_kg": self.masses_kg.tolist(),
                "best_iae_rad_s": self.best_iae.tolist(), "kths": list(TABLE_KTHS)}


def _cell(grid: np.ndarray, x: float) -> int:
    if len(grid) == 1:
        return 0
    index = int(np.searchsorted(grid, x, side="right")) - 1
    return min(max(index, 0), len(grid) - 2)


def _fraction(grid: np.ndarray, i: int, x: float) -> float:
    if len(grid) == 1:
        return 0.0
    return (x - grid[i]) / (grid[i + 1] - grid[i])


def _axis(lo: float, hi: float, points: int) -> np.ndarray:  # a fixed value: one point
    return np.array([lo]) if hi <= lo else np.linspace(lo, hi, points)


_TABLES: dict[str, IAETable] = {}  # one table per env and kwargs in a process (train.py --seeds runs several)


def baseline_iae_table(env_id: str, env_kwargs: dict[str, Any], kths: Sequence[float] = TABLE_KTHS,
                       points: tuple[int, int] = TABLE_POINTS) -> IAETable:
    """The corrected baseline's lowest IAE over ``kths`` on a grid over the env's task ranges (nominal plant)."""
    import json

    kwargs = {k: v for k, v in env_kwargs.items() if k not in _NOT_NOMINAL}
    key = json.dumps([env_id, kwargs, list(kths), list(points)], sort_keys=True, default=str)
    if key not in _TABLES:
        _TABLES[key] = _compute_table(env_id, kwargs, kths, points)
    return _TABLES[key]


def _compute_table(env_id: str, kwargs: dict[str, Any], kths: Sequence[float], points: tuple[int, int]) -> IAETable:
    import gymnasium as gym

    kwargs = {**kwargs, "action_mode": "residual"}
    probe = gym.make(env_id, **kwargs)
    arm: Any = probe.unwrapped  # a MuscleArmEnv: its task ranges, as the env resolved them
    (rise_lo, rise_hi), (mass_lo, mass_hi) = arm.dtheta_range, arm.mass_range
    rises = _axis(rise_lo, rise_hi, points[0])
    masses = _axis(mass_lo, mass_hi, points[1])
    probe.close()
    best = np.full((len(rises), len(masses)), np.inf)
    for kth in kths:
        env = gym.make(env_id, **{**kwargs, "kth": float(kth)})
        zero = np.zeros(env.action_space.shape or (), dtype=np.float32)
        for i, rise in enumerate(rises):
            for j, mass in enumerate(masses):
                env.reset(seed=0, options={"dtheta_deg": float(rise), "mass_kg": float(mass)})
                iae, done = 0.0, False
                while not done:
                    _, _, terminated, truncated, info = env.step(zero)
                    iae += float(info["step_iae_rad_s"])
                    done = terminated or truncated
                if not terminated:
                    best[i, j] = min(best[i, j], iae)
        env.close()
    if not np.all(np.isfinite(best)) or np.any(best <= 0):
        raise TrainingError(f"the baseline failed or tracked exactly on some task of {env_id}: "
                            f"best IAE {best.min():g}..{best.max():g}")
    return IAETable(rises, masses, best)


class BaselineNormalizedTracking(VecEnvWrapper):
    """Scales each episode's tracking reward by ``iae_scale / best_iae(task)`` (see the module docstring).

    ``env_id`` / ``env_kwargs`` name the env the table is computed on; without them they are read from the
    first sub-env's spec (what ``rl_zoo3`` gives a ``vec_env_wrapper``).
    """

    def __init__(self, venv: VecEnv, env_id: str | None = None, env_kwargs: dict[str, Any] | None = None,
                 clip: Sequence[float] = DEFAULT_CLIP, table: IAETable | None = None) -> None:
        super().__init__(venv)
        if env_id is None:
            spec = venv.get_attr("spec", [0])[0]
            if spec is None:
                raise TrainingError("BaselineNormalizedTracking needs env_id (the sub-envs have no spec)")
            env_id, env_kwargs = spec.id, dict(spec.kwargs)
        env_kwargs = dict(env_kwargs or {})
        lo, hi = (float(c) for c in clip)
        if not (0 < lo <= 1 <= hi and math.isfinite(hi)):
            raise TrainingError(f"clip must be (low, high) with 0 < low <= 1 <= high, got {tuple(clip)!r}")
        self.clip = (lo, hi)
        self.tracking_weight = float(env_kwargs.get("reward_tracking", 100.0))
        self.table = table if table is not None else baseline_iae_table(env_id, env_kwargs)
        self.iae_scale = self.table.geometric_mean
        # per sub-env: the last task seen and its factor (the task holds for a whole episode, so the table is
        # looked up once per episode rather than at every step)
        self._task_factor: list[tuple[float, float, float] | None] = [None] * self.num_envs

    def factor(self, rise_deg: float, mass_kg: float) -> float:
        """The tracking weight's factor on a task: ``iae_scale / best_iae``, clipped."""
        return float(np.clip(self.iae_scale / self.table(rise_deg, mass_kg), *self.clip))

    def _factor_of(self, i: int, info: dict[str, Any]) -> float:
        rise, mass = float(info["task_dtheta_deg"]), float(info["task_mass_kg"])
        cached = self._task_factor[i]
        if cached is None or cached[0] != rise or cached[1] != mass:
            cached = (rise, mass, self.factor(rise, mass))
            self._task_factor[i] = cached
        return cached[2]

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        rewards = np.array(rewards, dtype=np.float32, copy=True)
        for i, info in enumerate(infos):
            step_iae = float(info["step_iae_rad_s"])
            if not math.isfinite(step_iae):  # a failed step: the env already charged the failure
                continue
            rewards[i] -= self.tracking_weight * step_iae * (self._factor_of(i, info) - 1.0)
        return obs, rewards, dones, infos
