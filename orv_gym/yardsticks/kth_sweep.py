"""The baseline at constant priming thresholds k_th, rolled out over many tasks: the per-task table's raw data.

Every roll-out runs the env in ``action_mode="threshold"`` with one constant
action per episode, so that a k_th value here is exactly the one a
:class:`~orv_gym.yardsticks.table.KthTablePolicy` sends (the action is
float32; :func:`kth_of_action` is the kernel's own map back to k_th). On the
nominal plant a constant threshold action gives the baseline at that k_th bit
for bit (``tests/test_kth_table.py``). One batched env (``gym.make_vec``) rolls
out all k_th values of one task at once.

The episode's terms are kept apart (IAE, supply energy, failure), so the
objective can be formed afterwards for any weight of the energy term, which is
how one sweep gives the table a whole family of efficiency weights.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..envs.base import THRESHOLD_KTH_MIN
from ..versions import LATEST_VERSION
from ..versions import env_id as versioned_env_id

KTH_MAX = 1.0


def action_of_kth(kth: np.ndarray | float) -> np.ndarray:
    """The threshold-mode action (float32, in [-1, 1]) that asks for ``kth`` (the inverse of the kernel's map)."""
    k = np.asarray(kth, dtype=float)
    if not np.all(np.isfinite(k)) or np.any(k < THRESHOLD_KTH_MIN - 1e-12) or np.any(k > KTH_MAX + 1e-12):
        raise ValueError(f"k_th must be finite and in [{THRESHOLD_KTH_MIN}, {KTH_MAX}] (threshold mode), got {kth!r}")
    a = 2.0 * (k - THRESHOLD_KTH_MIN) / (KTH_MAX - THRESHOLD_KTH_MIN) - 1.0
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def kth_of_action(action: np.ndarray | float) -> np.ndarray:
    """The k_th the env runs for a threshold-mode action (orv_gym.envs.kernel.scale_action, in float64)."""
    a = np.clip(np.asarray(action, dtype=np.float32).astype(np.float64), -1.0, 1.0)
    return THRESHOLD_KTH_MIN + 0.5 * (a + 1.0) * (KTH_MAX - THRESHOLD_KTH_MIN)


@dataclass(frozen=True)
class ConstantKthRollouts:
    """Episode terms of the baseline at each k_th on one task: arrays of shape (len(kth),)."""

    kth: np.ndarray  # the k_th the env ran (kth_of_action of the float32 action)
    episode_return: np.ndarray
    iae: np.ndarray  # rad s, over [0, T]
    energy_supply_j: np.ndarray  # the reward's energy term's energy
    work_j: np.ndarray
    energy_in_j: np.ndarray
    failed: np.ndarray  # bool: the episode terminated on a physical failure

    @property
    def efficiency(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.energy_in_j > 0, self.work_j / self.energy_in_j, np.nan)


def threshold_env_id(valve: str, version: str = LATEST_VERSION) -> str:
    return versioned_env_id(valve, version)


def rollout_constant_kth(valve: str, dtheta_deg: float, mass_kg: float, kth_values: Sequence[float], *,
                         units: int = 2, version: str = LATEST_VERSION, env_kwargs: dict[str, Any] | None = None,
                         venv: Any = None) -> ConstantKthRollouts:
    """The baseline at every k_th of ``kth_values`` on one task (nominal plant), in one batched env.

    ``venv``: a batched threshold-mode env of ``len(kth_values)`` sub-envs to reuse (from :func:`make_sweep_env`).
    """
    actions = action_of_kth(np.asarray(kth_values, dtype=float)).reshape(-1, 1)
    n = actions.shape[0]
    own = venv is None
    if own:
        venv = make_sweep_env(valve, n, units=units, version=version, env_kwargs=env_kwargs)
    elif venv.num_envs != n:
        raise ValueError(f"venv has {venv.num_envs} sub-envs, the sweep {n} k_th values")
    try:
        _obs, _info = venv.reset(seed=0, options={"dtheta_deg": float(dtheta_deg), "mass_kg": float(mass_kg)})
        ret = np.zeros(n)
        iae = np.zeros(n)
        e_sup = np.zeros(n)
        work = np.zeros(n)
        e_in = np.zeros(n)
        failed = np.zeros(n, dtype=bool)
        done = np.zeros(n, dtype=bool)
        while not done.all():
            _obs, reward, terminated, truncated, info = venv.step(actions)
            live = ~done
            ret[live] += reward[live]
            iae[live] += info["step_iae_rad_s"][live]
            e_sup[live] += info["energy_supply_j"][live]
            work[live] += info["work_j"][live]
            e_in[live] += info["energy_in_j"][live]
            failed |= live & terminated
            done |= terminated | truncated
    finally:
        if own:
            venv.close()
    return ConstantKthRollouts(kth=kth_of_action(actions[:, 0]), episode_return=ret, iae=iae,
                               energy_supply_j=e_sup, work_j=work, energy_in_j=e_in, failed=failed)


def make_sweep_env(valve: str, num_envs: int, *, units: int = 2, version: str = LATEST_VERSION,
                   env_kwargs: dict[str, Any] | None = None):
    """A batched threshold-mode env of ``num_envs`` nominal arms, wide enough for any task the sweep asks."""
    import gymnasium as gym

    kwargs = {"action_mode": "threshold", "units": units, **(env_kwargs or {})}
    return gym.make_vec(threshold_env_id(valve, version), num_envs=num_envs,
                        vectorization_mode="vector_entry_point", **kwargs)
