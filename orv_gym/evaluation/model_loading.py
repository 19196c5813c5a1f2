"""Trained models: their run folders read into specs (:class:`~.policy_spec.PolicySpec`), and the models loaded.

Two kinds of run folder are read, and scored the same way:

* a run folder written by the training (``config.json`` with ``algo``,
  ``env_id``, ``env_kwargs``; ``best_model.zip`` and/or ``model.zip``;
  optionally ``vecnormalize.pkl`` / ``best_vecnormalize.pkl``), or a ``.zip``
  model file inside such a folder; a multi-seed root (``seeds.json``,
  ``seed_<N>/``) holds one such folder per seed;
* an RL Zoo run folder (``logs/sac/orv_gym-ORVArm-v1_1``: the model zip
  ``orv_gym-ORVArm-v1.zip`` and/or ``best_model.zip``, and the folder
  ``orv_gym-ORVArm-v1/`` with ``config.yml``, ``args.yml`` and, when
  normalized, ``vecnormalize.pkl``), or a model ``.zip`` in one: its algo and
  env id come from ``args.yml``, its env kwargs from ``config.yml`` (else the
  command line's in ``args.yml``).

Reading a folder only reads files; :func:`load_model` loads the SB3 model
(once per process, :data:`MODEL_CACHE`), and every failure is an
:class:`~.conditions.EvaluationError` naming the path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..algorithms import UnknownAlgorithmError, algorithm_class
from ..text import one_line
from ..versions import VERSIONS, parse_env_id
from ..versions import env_id as versioned_env_id
from .conditions import EvaluationError
from .policy_spec import PolicySpec

MODEL_FILES = ("best_model.zip", "model.zip")  # preferred first
SEEDS_MANIFEST = "seeds.json"  # a multi-seed root (orv_gym.sweeps.seeds): ROOT/seeds.json, ROOT/seed_<N>/
#: (model path, algo) -> the loaded model, per process (each worker clears and fills its own)
MODEL_CACHE: dict[tuple[str, str], Any] = {}


def _registered(env_id: str) -> bool:
    try:
        parse_env_id(env_id)
    except ValueError:
        return False
    return True


def _known_ids() -> list[str]:
    return sorted(versioned_env_id(v, n) for n in VERSIONS for v in ("orv", "mvs"))


def canonical_env_id(env_id: str | None) -> str:
    """The env id without gymnasium's ``orv_gym:`` module prefix."""
    text = str(env_id)
    return text.split(":", 1)[1] if text.startswith("orv_gym:") else text


def is_seeds_root(path: Path) -> bool:
    """Whether ``path`` is a multi-seed root (it holds ``seeds.json``)."""
    return (path / SEEDS_MANIFEST).is_file()


def seed_runs(root: Path) -> list[Path]:
    """The seeds' run folders of a multi-seed root, by seed; EvaluationError if none holds a model."""
    def seed_of(p: Path) -> int:
        try:
            return int(p.name.removeprefix("seed_"))
        except ValueError:
            return -1

    runs = sorted((p for p in root.glob("seed_*") if p.is_dir() and seed_of(p) >= 0), key=seed_of)
    runs = [p for p in runs if any((p / n).is_file() for n in MODEL_FILES)]
    if not runs:
        raise EvaluationError(f"policy path {str(root)!r}: a multi-seed root ({SEEDS_MANIFEST}) whose seed_<N>/ "
                              f"folders hold no model ({' or '.join(MODEL_FILES)}) yet")
    return runs


def final_model(run: Path) -> Path:
    """A seed's final model (no selection on any evaluation), else the run folder's preferred one."""
    return run / "model.zip" if (run / "model.zip").is_file() else run


def run_label(folder: Path) -> str:
    """A run folder's label: its name, or ``ROOT/seed_<N>`` for a seed of a multi-seed root."""
    folder = folder.resolve()
    if is_seeds_root(folder.parent):
        return f"{folder.parent.name}/{folder.name}"
    return folder.name


def zoo_yaml(path: Path) -> Any:
    """A YAML file written by the RL Zoo (``yaml.dump`` of OrderedDicts and tuples), read without running code."""
    import yaml

    class ZooLoader(yaml.SafeLoader):
        pass

    def ordered_dict(loader, node):
        args = loader.construct_sequence(node, deep=True)
        return dict(args[0]) if args else {}

    ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    ZooLoader.add_constructor("tag:yaml.org,2002:python/tuple",
                              lambda loader, node: tuple(loader.construct_sequence(node, deep=True)))
    return yaml.load(path.read_text(), Loader=ZooLoader)  # noqa: S506 - SafeLoader subclass, two data tags only


def _zoo_params_folder(folder: Path) -> Path | None:
    """The RL Zoo's ``<env_name>/`` folder (args.yml + config.yml) inside a Zoo run folder, if it is one."""
    found = sorted(p.parent for p in folder.glob("*/args.yml") if (p.parent / "config.yml").is_file())
    return found[0] if found else None


def _zoo_spec(path: Path, folder: Path, params: Path, model: Path | None) -> PolicySpec:
    """A PolicySpec from an RL Zoo run folder (``model`` None: best_model.zip, else ``<env_name>.zip``)."""
    import yaml

    where = f"policy path {str(path)!r}"
    try:
        args = zoo_yaml(params / "args.yml")
        config = zoo_yaml(params / "config.yml")
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise EvaluationError(f"{where}: cannot read the RL Zoo's {str(params)!r} args.yml/config.yml: "
                              f"{one_line(exc)}") from None
    if not isinstance(args, dict) or not isinstance(config, dict):
        raise EvaluationError(f"{where}: {str(params)!r}: args.yml and config.yml must be mappings")
    algo, env_id = args.get("algo"), args.get("env")
    env_kwargs = config.get("env_kwargs") or args.get("env_kwargs") or {}
    if not isinstance(algo, str) or not isinstance(env_id, str) or not isinstance(env_kwargs, dict):
        raise EvaluationError(f"{where}: {str(params / 'args.yml')!r} needs algo and env (strings), env_kwargs "
                              "a mapping")
    if not _registered(env_id):
        raise EvaluationError(f"{where}: env {env_id!r} is not one of {_known_ids()}")
    if model is None:
        names = ["best_model.zip", f"{params.name}.zip"]
        model = next((folder / n for n in names if (folder / n).is_file()), None)
        if model is None:
            raise EvaluationError(f"{where}: RL Zoo run folder holds neither {' nor '.join(names)}")
        label = folder.resolve().name
    else:
        label = f"{folder.resolve().name}/{model.stem}"
    vecnorm = params / "vecnormalize.pkl"
    return PolicySpec(
        label=label, kind="learned", model_path=str(model), algo=algo.lower(), env_id=canonical_env_id(env_id),
        env_kwargs=dict(env_kwargs), vecnormalize_path=str(vecnorm) if vecnorm.is_file() else None,
        source=str(model),
    )


def learned_spec(path: Path) -> PolicySpec:
    """The spec of a trained model: a run folder (ours or the RL Zoo's) or a ``.zip`` model file in one."""
    if not path.exists():
        raise EvaluationError(f"policy path {str(path)!r} does not exist")
    run_folder = path if path.is_dir() else path.parent
    zoo_params = None if (run_folder / "config.json").is_file() else _zoo_params_folder(run_folder)
    if zoo_params is not None:
        if not path.is_dir() and path.suffix.lower() != ".zip":
            raise EvaluationError(f"policy path {str(path)!r}: expected a run folder or a .zip model file")
        return _zoo_spec(path, run_folder, zoo_params, None if path.is_dir() else path)
    if path.is_dir():
        folder = path
        model = next((folder / n for n in MODEL_FILES if (folder / n).is_file()), None)
        if model is None:
            raise EvaluationError(
                f"policy path {str(path)!r}: run folder holds neither {' nor '.join(MODEL_FILES)}"
            )
        label = run_label(folder)
    else:
        if path.suffix.lower() != ".zip":
            raise EvaluationError(f"policy path {str(path)!r}: expected a run folder or a .zip model file")
        model, folder = path, path.parent
        label = f"{run_label(folder)}/{path.stem}"
    config_file = folder / "config.json"
    if not config_file.is_file():
        raise EvaluationError(f"policy path {str(path)!r}: no config.json in {str(folder)!r}")
    try:
        config = json.loads(config_file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise EvaluationError(f"policy path {str(path)!r}: cannot read {str(config_file)!r}: {exc}") from None
    if not isinstance(config, dict):
        raise EvaluationError(f"policy path {str(path)!r}: {str(config_file)!r} is not a JSON object")
    algo, env_id = config.get("algo"), config.get("env_id")
    env_kwargs = config.get("env_kwargs", {}) or {}
    if not isinstance(algo, str) or not isinstance(env_id, str) or not isinstance(env_kwargs, dict):
        raise EvaluationError(
            f"policy path {str(path)!r}: {str(config_file)!r} needs \"algo\" (string), \"env_id\" (string) "
            "and \"env_kwargs\" (object)"
        )
    if not _registered(env_id):
        raise EvaluationError(f"policy path {str(path)!r}: env_id {env_id!r} is not one of {_known_ids()}")
    # the statistics saved with the model: best_model.zip <-> best_vecnormalize.pkl (train.py), else vecnormalize.pkl
    candidates = ([folder / "best_vecnormalize.pkl"] if model.stem == "best_model" else []) + [
        folder / "vecnormalize.pkl"
    ]
    vecnorm = next((c for c in candidates if c.is_file()), None)
    return PolicySpec(
        label=label, kind="learned", model_path=str(model), algo=algo, env_id=canonical_env_id(env_id),
        env_kwargs=dict(env_kwargs), vecnormalize_path=None if vecnorm is None else str(vecnorm),
        source=str(model),
    )


def load_model(spec: PolicySpec) -> Any:
    """The SB3 model of a learned spec, on the CPU, loaded once per process (:data:`MODEL_CACHE`)."""
    key = (str(spec.model_path), str(spec.algo))
    if key in MODEL_CACHE:
        return MODEL_CACHE[key]
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    try:
        cls = algorithm_class(str(spec.algo))
    except UnknownAlgorithmError as exc:
        raise EvaluationError(f"policy path {spec.model_path!r}: {exc} (config.json \"algo\")") from None
    try:
        model = cls.load(str(spec.model_path), device="cpu")
    except Exception as exc:  # noqa: BLE001 - a corrupt zip raises anything from zipfile to torch
        raise EvaluationError(
            f"policy path {spec.model_path!r}: cannot load it as a {cls.__name__} model: {one_line(exc)}"
        ) from None
    MODEL_CACHE[key] = model
    return model
