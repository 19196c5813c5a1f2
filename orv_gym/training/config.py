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
from ..tasks import validation_conditions
from ..text import one_line

#: the shipped defaults, package data of orv_gym: one file per algorithm in the RL Zoo's layout (<algo>.yml)
HYPERPARAMS_DIR = Path(str(resources.files("orv_gym") / "hyperparams"))
HYPERPARAMS_FILE = HYPERPARAMS_DIR  # the old name: the folder train.py reads <algo>.yml from by default
# keys of a hyperparameter entry that are not constructor arguments (the Zoo's names)
RUN_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "env_kwargs", "vec_env_wrapper")
# What a bare ``python train.py`` trains: the README's recipe. PPO with its shipped hyperparameters
# (hyperparams/ppo.yml: the learned k_th schedule, i.e. the "threshold" action mode, 500 000 steps on 8 envs, the
# per-task normalized tracking reward on the ORV) on the latest ORV env, the 8 arms stepped in one compiled call.
# Another algorithm or action mode is one flag away (--algo sac, --env-kwargs action_mode=residual).
DEFAULT_ALGO = "ppo"
DEFAULT_VEC_ENV = "batched"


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


def hyperparams_path(path: str | Path | None, algo: str) -> Path:
    """The YAML file to read for ``algo``: ``path``, ``path/<algo>.yml`` for a folder, the shipped one for None."""
    base = Path(path) if path else HYPERPARAMS_DIR
    if base.is_dir():
        candidate = base / f"{algo}.yml"
        if not candidate.is_file():
            known = sorted(p.stem for p in base.glob("*.yml"))
            raise TrainingError(f"hyperparameter folder {base} has no {algo}.yml "
                                f"(it has: {', '.join(known) or 'none'})")
        return candidate
    if not base.is_file():
        raise TrainingError(f"hyperparameter file not found: {base}")
    return base


def _is_legacy_table(table: dict[str, Any]) -> bool:
    """orv_gym's first layout, ``{env_id or "default": {algo: {...}}}`` (still read, so saved files keep working)."""
    from ..algorithms import algorithms

    names = set(algorithms())
    entries = [v for v in table.values() if isinstance(v, dict) and v]
    return bool(entries) and all(set(v) <= names for v in entries)


def zoo_value(key: str, value: Any, where: str) -> Any:
    """A Zoo-style string value as data: ``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"`` -> a dict.

    Only literal keyword arguments (and ``nn.X`` / ``th.nn.X`` names, kept as the name ``"X"``) are accepted:
    nothing is evaluated.
    """
    import ast

    if not (isinstance(value, str) and value.strip().startswith("dict(")):
        return value
    try:
        call = ast.parse(value.strip(), mode="eval").body
    except SyntaxError:
        raise TrainingError(f"{where}: {key} {value!r} is not a dict(...) expression") from None
    if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "dict"
            and not call.args):
        raise TrainingError(f"{where}: {key} {value!r}: expected dict(name=value, ...)")
    out: dict[str, Any] = {}
    for kw in call.keywords:
        node = kw.value
        if isinstance(node, ast.Attribute) and kw.arg == "activation_fn":
            out[str(kw.arg)] = node.attr
            continue
        try:
            out[str(kw.arg)] = ast.literal_eval(node)
        except ValueError:
            raise TrainingError(
                f"{where}: {key} {value!r}: {kw.arg}= must be a literal (or nn.Name for activation_fn)"
            ) from None
    return out


def load_hyperparams(path: str | Path | None, env_id: str, algo: str) -> dict[str, Any]:
    """Hyperparameters of ``algo`` on ``env_id``, read the way ``rl_zoo3.train --conf-file`` reads them.

    The file is the RL Zoo's layout, one file per algorithm: ``{env_id or "default": {param: value}}``,
    the env's keyword arguments under ``env_kwargs``. ``path`` may be that file, a folder holding
    ``<algo>.yml`` or None (the shipped defaults, :data:`HYPERPARAMS_DIR`). orv_gym's first layout
    (``{env_id or "default": {algo: {...}}}``) is still read.
    """
    import yaml

    file = hyperparams_path(path, algo)
    try:
        table = yaml.safe_load(file.read_text()) or {}
    except yaml.YAMLError as exc:
        raise TrainingError(f"hyperparameter file {file} is not valid YAML: {one_line(str(exc))}") from None
    if not isinstance(table, dict):
        raise TrainingError(f"hyperparameter file {file} must map env ids (or 'default') to hyperparameters")
    if _is_legacy_table(table):
        entry = (table.get(env_id) or {}).get(algo)
        if entry is None:
            entry = (table.get("default") or {}).get(algo)
        if entry is None:
            raise TrainingError(f"{file} has no hyperparameters for algo {algo!r} under {env_id!r} or 'default'")
    else:
        entry = table.get(env_id, table.get("default"))
        if entry is None:
            raise TrainingError(f"{file} has no hyperparameters under {env_id!r} or 'default' (keys: {sorted(table)})")
    if not isinstance(entry, dict):
        raise TrainingError(f"{file}: the entry for {env_id!r} must map hyperparameter names to values")
    where = str(file)
    out = {key: zoo_value(key, value, where) for key, value in entry.items()}
    env_kwargs = out.get("env_kwargs")
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise TrainingError(f"{file}: env_kwargs must be a mapping of env keyword arguments, got {env_kwargs!r}")
    normalize = out.get("normalize")
    if normalize and not _is_legacy_table(table):
        # the Zoo's reading: true = VecNormalize's defaults (observations and rewards), the algorithm's gamma
        normalize = {"norm_obs": True, "norm_reward": True} if normalize is True else dict(normalize)
        if "gamma" in out:
            normalize["gamma"] = out["gamma"]
        out["normalize"] = normalize
    return out


def vec_env_wrapper(value: Any, where: str) -> tuple[type, dict[str, Any]] | None:
    """The Zoo's ``vec_env_wrapper`` entry (``"module.Class"`` or ``[{"module.Class": {kwargs}}]``, one
    wrapper) as (class, kwargs); only classes of orv_gym and Stable-Baselines3 are imported."""
    import importlib

    if value is None:
        return None
    if isinstance(value, list):
        if len(value) != 1:
            raise TrainingError(f"{where}: vec_env_wrapper takes one wrapper here, got {value!r}")
        value = value[0]
    kwargs: dict[str, Any] = {}
    if isinstance(value, dict):
        if len(value) != 1:
            raise TrainingError(f"{where}: vec_env_wrapper {value!r}: expected {{'module.Class': {{kwargs}}}}")
        value, kwargs = next(iter(value.items()))
        kwargs = dict(kwargs or {})
    if not isinstance(value, str) or "." not in value:
        raise TrainingError(f"{where}: vec_env_wrapper must name a class as 'module.Class', got {value!r}")
    module_name, class_name = value.rsplit(".", 1)
    if module_name.split(".")[0] not in ("orv_gym", "stable_baselines3"):
        raise TrainingError(f"{where}: vec_env_wrapper {value!r}: only orv_gym and stable_baselines3 classes")
    try:
        cls = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError):
        raise TrainingError(f"{where}: vec_env_wrapper {value!r} cannot be imported") from None
    return cls, kwargs


def check_algo_kwargs(cls: type, kwargs: dict[str, Any]) -> None:
    """Refuse a hyperparameter the algorithm's constructor does not take."""
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}  # type: ignore[misc]
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise TrainingError(
            f"{cls.__name__} does not take hyperparameter(s) {unknown}; it takes {sorted(accepted)}"
        )


def _linear_schedule(start: float):
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * start

    return schedule


def constructor_kwargs(algo_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The algorithm's constructor arguments from the YAML's: ``policy_kwargs.activation_fn`` named -> torch class,
    the Zoo's ``lin_<value>`` schedules (learning_rate, clip_range) -> linear schedules."""
    kwargs = dict(algo_kwargs)
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        value = kwargs.get(key)
        if isinstance(value, str) and value.startswith("lin_"):
            try:
                kwargs[key] = _linear_schedule(float(value[4:]))
            except ValueError:
                raise TrainingError(f"{key} {value!r}: expected lin_<number>") from None
    policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
    if isinstance(policy_kwargs.get("activation_fn"), str):
        import torch.nn as nn

        policy_kwargs["activation_fn"] = getattr(nn, policy_kwargs["activation_fn"])
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def default_eval_conditions(units: int = 2) -> list[dict[str, float]]:
    """The periodic evaluation's conditions as reset options: the validation set of a bundle of ``units``
    muscles (:func:`orv_gym.tasks.validation_conditions`; two muscles: ``TRAINING_EVAL_CONDITIONS``)."""
    return [{"dtheta_deg": rise, "mass_kg": mass} for rise, mass in validation_conditions(units)]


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
    #: the Zoo's ``vec_env_wrapper`` of the hyperparameter file (training and evaluation envs), as written there
    vec_env_wrapper: Any = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)
