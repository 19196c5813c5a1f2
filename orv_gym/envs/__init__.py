"""Gymnasium environments: ORVArm and MVSArm, every version (their info keys and code tables: ``envs/info.py``)."""

from .info import INFO_KEYS, MUSCLE_FAULT_KINDS, STATUS_NAMES, status_name
from .mvs_arm import MVSArmEnv
from .orv_arm import ORVArmEnv

__all__ = ["ORVArmEnv", "MVSArmEnv", "INFO_KEYS", "STATUS_NAMES", "MUSCLE_FAULT_KINDS", "status_name"]
