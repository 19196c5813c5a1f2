"""The RL algorithms the package trains and loads: one table, name -> Stable-Baselines3 class.

Training (``orv_gym.training``) builds models from it and the evaluation
(``orv_gym.evaluation``) loads trained models through it, so both accept the
same names. Only algorithms for continuous (Box) actions are listed: the
environments' actions are continuous.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

SB3_ALGORITHMS = ("A2C", "DDPG", "PPO", "SAC", "TD3")
CONTRIB_ALGORITHMS = ("ARS", "CrossQ", "TQC", "TRPO")  # sb3-contrib's, when installed


class UnknownAlgorithmError(ValueError):
    """An algorithm name that is not in the table; the message lists the known ones."""


def algorithms() -> dict[str, type[BaseAlgorithm]]:
    """Lower-case algorithm name -> SB3 (or sb3-contrib) class."""
    import stable_baselines3

    table: dict[str, type[BaseAlgorithm]] = {name.lower(): getattr(stable_baselines3, name) for name in SB3_ALGORITHMS}
    try:
        import sb3_contrib
    except ImportError:  # sb3-contrib is optional
        return table
    table.update({n.lower(): getattr(sb3_contrib, n) for n in CONTRIB_ALGORITHMS if hasattr(sb3_contrib, n)})
    return table


def algorithm_class(name: str) -> type[BaseAlgorithm]:
    """The class named ``name`` (case-insensitive)."""
    table = algorithms()
    try:
        return table[str(name).lower()]
    except KeyError:
        raise UnknownAlgorithmError(f"unknown algorithm {name!r}; choose one of {sorted(table)}") from None


def is_off_policy(cls: type) -> bool:
    """Whether the algorithm learns from a replay buffer (which a checkpoint must then hold)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    return issubclass(cls, OffPolicyAlgorithm)
