"""The study's baseline as an SB3-style policy, for scripts run from a checkout.

The policy itself lives in the package (:mod:`orv_gym.baseline_policy`), so
the library needs nothing from this folder; this module keeps
``from agents.baseline import BaselinePolicy`` working.
"""

from orv_gym.baseline_policy import BaselinePolicy

__all__ = ["BaselinePolicy"]
