"""Gymnasium environments: ORVArm-v0 and MVSArm-v0."""

from .mvs_arm import MVSArmEnv
from .orv_arm import ORVArmEnv

__all__ = ["ORVArmEnv", "MVSArmEnv"]
