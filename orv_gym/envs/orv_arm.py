"""ORVArm (``orv_gym/ORVArm-vN``): the arm driven through the orderly recruitment valve (one spool, n ports)."""

from __future__ import annotations

from ._docs import env_docstring
from .base import MuscleArmEnv


class ORVArmEnv(MuscleArmEnv):
    valve_type = "orv"


ORVArmEnv.__doc__ = env_docstring(
    """
    ## ORVArm (`@ORV_ID@`)

    The muscles are fed by the **orderly recruitment valve**: one spool whose
    travel opens port 1 to supply, then (after a dead band) port 2, and so on,
    so one input recruits the muscles in order. Ports open to the same chamber
    exchange fluid (cross-flow). The ORV cannot skip a unit, and priming unit
    k+1 opens port k fully: its architectural limits.
""",
)
