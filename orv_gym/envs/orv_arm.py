"""ORVArm-v0: the arm driven through the orderly recruitment valve (one spool, n ports)."""

from __future__ import annotations

from ._docs import COMMON
from .base import MuscleArmEnv


class ORVArmEnv(MuscleArmEnv):
    valve_type = "orv"


ORVArmEnv.__doc__ = (
    """
    ## ORVArm-v0

    The muscles are fed by the **orderly recruitment valve**: one spool whose
    travel opens port 1 to supply, then (after a dead band) port 2, and so on,
    so one input recruits the muscles in order. Ports open to the same chamber
    exchange fluid (cross-flow). The ORV cannot skip a unit, and priming unit
    k+1 opens port k fully: its architectural limits.
"""
    + COMMON
)
