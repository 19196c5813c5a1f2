"""The env settings a policy is trained for, carried by the action space (and so saved with every SB3 model).

ORVArm-v0 / MVSArm-v0 in ``"direct"`` and ``"residual"`` mode have the same
spaces, and so have the same mode at two agent periods: a model run in the
wrong one would not fail, it would silently act on another problem. The envs'
action space is therefore an :class:`ArmActionSpace`, a Gymnasium ``Box`` that
also carries :data:`SETTING_KEYS` of the env that made it (``action_mode``,
``agent_dt`` and, under the residual and threshold modes, the baseline's
``controller`` law and ``kth``). SB3 pickles the action space into every saved
model. Two ``ArmActionSpace`` compare equal only when their
:data:`EQUALITY_KEYS` (``action_mode``, ``agent_dt``: what an action means
and how long it is held) agree, so ``SAC.load(path, env=env)`` (and with it
``rl_zoo3.record_video``) refuses an env in another mode or at another agent
period. The baseline's law and ``kth`` stay out of the equality, so that a
vector env may mix arms with different baselines (Gymnasium's vector envs
require equal spaces); orv_gym's own loaders and ``BaselinePolicy`` check
all four and say which setting differs (:func:`mismatch`). A plain ``Box``
(a model saved before this class existed) compares like a ``Box``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

#: the env settings a model carries in its action space
SETTING_KEYS = ("action_mode", "agent_dt", "controller", "kth")
#: the settings the action space's equality (and so SB3's load check) compares
EQUALITY_KEYS = ("action_mode", "agent_dt")  # the settings space equality (and so SB3's load check) compares
BASELINE_MODES = ("residual", "threshold")  # the modes whose actions act on top of the baseline


def env_settings(action_mode: str, agent_dt: float, controller: str, kth: float | str) -> dict[str, Any]:
    """The settings an env's policy depends on: the baseline's law and k_th only where the baseline runs.

    ``kth`` is a number, or ``"table"`` for a baseline that takes each episode's k_th from the per-task table.
    """
    out: dict[str, Any] = {"action_mode": str(action_mode), "agent_dt": round(float(agent_dt), 12)}
    if action_mode in BASELINE_MODES:
        out["controller"] = str(controller)
        out["kth"] = kth if isinstance(kth, str) else float(kth)
    return out


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return bool(a == b)


def mismatch(trained: dict[str, Any] | None, env: dict[str, Any] | None,
             keys: tuple[str, ...] = SETTING_KEYS) -> str | None:
    """``None`` when the settings agree (or either side carries none), else ``"agent_dt 0.005 (trained) != 0.001"``."""
    if not trained or not env:
        return None
    bad = [f"{key} {trained.get(key)!r} (trained) != {env.get(key)!r} (env)"
           for key in keys if (key in trained or key in env) and not _same(trained.get(key), env.get(key))]
    return "; ".join(bad) or None


def settings_of(space: Any) -> dict[str, Any] | None:
    """The settings an action space carries (``None`` for a plain space)."""
    return dict(space.env_settings) if isinstance(space, ArmActionSpace) else None


class ArmActionSpace(spaces.Box):
    """``Box(-1, 1, shape, float32)`` plus ``env_settings`` (see the module docstring)."""

    def __init__(self, low: Any, high: Any, shape: tuple[int, ...], dtype: Any = np.float32, *,
                 env_settings: dict[str, Any], seed: Any = None) -> None:
        super().__init__(low, high, shape=shape, dtype=dtype, seed=seed)
        self.env_settings = dict(env_settings)

    def __eq__(self, other: object) -> bool:
        if not super().__eq__(other):
            return False
        if isinstance(other, ArmActionSpace):
            return mismatch(self.env_settings, other.env_settings, EQUALITY_KEYS) is None
        return True

    __hash__ = None  # type: ignore[assignment]  # like Box: mutable, compared by value

    def __repr__(self) -> str:
        settings = ", ".join(f"{k}={v!r}" for k, v in self.env_settings.items())
        return f"{super().__repr__()[:-1]}, {settings})"
