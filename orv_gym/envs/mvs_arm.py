"""MVSArm (``orv_gym/MVSArm-vN``): the arm driven through a multi-valve system (one servo valve per muscle)."""

from __future__ import annotations

from ._docs import env_docstring
from .base import MuscleArmEnv


class MVSArmEnv(MuscleArmEnv):
    valve_type = "mvs"


MVSArmEnv.__doc__ = env_docstring(
    """
    ## MVSArm (`@MVS_ID@`)

    The muscles are fed by a **multi-valve system**: one critically lapped
    servo valve per muscle, each with the ORV's spool dynamics and sizing, no
    coupling between muscles. The agent (in direct mode) commands every valve.
""",
)
