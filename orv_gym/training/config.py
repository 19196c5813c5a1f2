"""A training run's configuration: hyperparameter files, env kwargs, the resolved :class:`RunConfig`."""

from __future__ import annotations

import inspect
import json
import sys
import time
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..algorithms import UnknownAlgorithmError, algorithm_class

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
from ..tasks import TRAINING_EVAL_CONDITIONS

# the shipped defaults, package data of orv_gym
HYPERPARAMS_FILE = Path(str(resources.files("orv_gym") / "hyperparams.yml"))


class TrainingError(ValueError):
    """A training configuration that cannot run, with the offending value named."""


def algorithm(name: str) -> type[BaseAlgorithm]:
    """The algorithm class named ``name``; a TrainingError naming the known ones otherwise."""
    try:
        return algorithm_class(name)
    except UnknownAlgorithmError as exc:
        raise TrainingError(str(exc)) from None


def parse_env_kwargs(text: str | None) -> dict[str, Any]:
    """``'{"a": 1}'`` (JSON) or ``'a=1,b=residual'`` (values parsed as JSON when they can be)."""
    if not text:
        return {}
    text = text.strip()
    if text.startswith("{"):
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TrainingError(f"--env-kwargs is not valid JSON ({exc}): {text!r}") from None
        if not isinstance(value, dict):
            raise TrainingError(f"--env-kwargs must be a JSON object, got {text!r}")
        return value
    out: dict[str, Any] = {}
    for item in text.split(","):
        if "=" not in item:
            raise TrainingError(f"--env-kwargs item {item!r} is not key=value")
        key, raw = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.strip()] = raw.strip()
    return out


def load_hyperparams(path: str | Path | None, env_id: str, algo: str) -> dict[str, Any]:
    """Hyperparameters for (env id, algo) from a YAML file shaped ``{env_id or "default": {algo: {...}}}``.

    ``path`` None: the shipped defaults (:data:`HYPERPARAMS_FILE`).
    """
    import yaml

    path = Path(path) if path else HYPERPARAMS_FILE
    if not path.is_file():
        raise TrainingError(f"hyperparameter file not found: {path}")
    try:
        table = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise TrainingError(f"hyperparameter file {path} is not valid YAML: {exc}") from None
    if not isinstance(table, dict):
        raise TrainingError(f"hyperparameter file {path} must map env ids to algorithms")
    entry = (table.get(env_id) or {}).get(algo)
    if entry is None:
        entry = (table.get("default") or {}).get(algo)
    if entry is None:
        raise TrainingError(f"{path} has no hyperparameters for algo {algo!r} under {env_id!r} or 'default'")
    return dict(entry)


def check_algo_kwargs(cls: type, kwargs: dict[str, Any]) -> None:
    """Refuse a hyperparameter the algorithm's constructor does not take."""
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}  # type: ignore[misc]
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise TrainingError(
            f"{cls.__name__} does not take hyperparameter(s) {unknown}; it takes {sorted(accepted)}"
        )


def constructor_kwargs(algo_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The algorithm's constructor arguments from the YAML's: ``policy_kwargs.activation_fn`` named -> torch class."""
    kwargs = dict(algo_kwargs)
    policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
    if isinstance(policy_kwargs.get("activation_fn"), str):
        import torch.nn as nn

        policy_kwargs["activation_fn"] = getattr(nn, policy_kwargs["activation_fn"])
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def default_eval_conditions() -> list[dict[str, float]]:
    """The periodic evaluation's conditions (:data:`orv_gym.tasks.TRAINING_EVAL_CONDITIONS`) as reset options."""
    return [{"dtheta_deg": rise, "mass_kg": mass} for rise, mass in TRAINING_EVAL_CONDITIONS]


def library_versions() -> dict[str, str]:
    """Versions of the libraries a run depends on (SB3's ``get_system_info`` plus numba, sb3-contrib, orv_gym)."""
    import numba
    from stable_baselines3.common.utils import get_system_info

    import orv_gym

    info, _ = get_system_info(print_info=False)
    names = {"Python": "python", "OS": "platform", "Numpy": "numpy", "PyTorch": "torch",
             "Stable-Baselines3": "stable_baselines3", "Gymnasium": "gymnasium"}
    versions = {ours: info[theirs] for theirs, ours in names.items() if theirs in info}
    versions.setdefault("python", sys.version.split()[0])
    versions["numba"] = numba.__version__
    versions["orv_gym"] = orv_gym.__version__
    try:
        import sb3_contrib
    except ImportError:
        return versions
    versions["sb3_contrib"] = sb3_contrib.__version__
    return versions


def wall_clock() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


@dataclass
class RunConfig:
    """Everything a run was started with (``config.json`` of its folder)."""

    env_id: str
    algo: str
    timesteps: int
    seed: int
    n_envs: int
    vec_env: str
    env_kwargs: dict[str, Any]
    algo_kwargs: dict[str, Any]
    policy: str
    normalize: dict[str, Any] | None
    eval_freq: int
    eval_conditions: list[dict[str, float]]
    save_freq: int
    device: str
    out: str
    hyperparams_file: str
    versions: dict[str, str] = field(default_factory=dict)
    started: str = ""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)
