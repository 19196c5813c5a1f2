"""Policies to evaluate: specs from the command line, loading trained models, and actors (obs -> action).

Policy specs (:func:`parse_policy`):

* ``baseline`` / ``baseline:kth=0.8`` / ``baseline:controller=study,kth=0.8``:
  the baseline controller, by default the corrected law (``controller=study``:
  the study's printed law). The env runs it itself (``action_mode="residual"``,
  ``kth=...``, ``controller=...``) and the policy sends zero actions, which
  reproduces ``orv-simulate`` exactly.
  :class:`orv_gym.baseline_policy.BaselinePolicy` acting through
  ``action_mode="direct"`` (the SB3 ``predict`` path) gives the same numbers
  to the float32 rounding of the observation it reads (tested).
* a run folder written by the training (``config.json`` with ``algo``,
  ``env_id``, ``env_kwargs``; ``best_model.zip`` and/or ``model.zip``;
  optionally ``vecnormalize.pkl`` / ``best_vecnormalize.pkl``), or a ``.zip``
  model file inside such a folder. It is evaluated on the valve of its
  ``env_id`` only.
* an RL Zoo run folder (``logs/sac/orv_gym-ORVArm-v1_1``: the model zip
  ``orv_gym-ORVArm-v1.zip`` and/or ``best_model.zip``, and the folder
  ``orv_gym-ORVArm-v1/`` with ``config.yml``, ``args.yml`` and, when
  normalized, ``vecnormalize.pkl``), or a model ``.zip`` in one: its algo and
  env id come from ``args.yml``, its env kwargs from ``config.yml`` (else the
  command line's in ``args.yml``), and it is scored exactly like our own runs.

A learned model's action space carries the env settings it was trained with
(:mod:`orv_gym.envs.settings`); loading it for an env with another
``action_mode``, ``agent_dt``, ``controller`` or ``kth`` is refused, naming
the setting.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..algorithms import UnknownAlgorithmError, algorithm_class
from ..params import CONTROLLER_LAWS
from ..text import one_line
from ..versions import LATEST_VERSION, VERSIONS, parse_env_id
from ..versions import env_id as versioned_env_id
from .conditions import Condition, EvaluationError

MODEL_FILES = ("best_model.zip", "model.zip")  # preferred first
# env kwargs that the evaluation sets itself (the condition) or that make no sense here
FORCED_ENV_KWARGS = ("dtheta_deg", "mass_kg", "period_s", "render_mode")
RANDOMIZATION_ENV_KWARGS = ("obs_noise", "randomize")
DEFAULT_UNITS = 2  # the envs' default bundle (the study's)
MAX_UNITS = 16  # SystemParams.validate's limit


@dataclass(frozen=True)
class PolicySpec:
    """What a worker needs to rebuild a policy (picklable: no model objects)."""

    label: str
    kind: str  # "baseline" | "learned"
    kth: float = 1.0
    controller: str = "corrected"  # baseline: its law
    model_path: str | None = None
    algo: str | None = None
    env_id: str | None = None  # learned: the run's env id
    version: str = LATEST_VERSION  # baseline: the env version it runs on (learned: from env_id)
    units: int = DEFAULT_UNITS  # baseline: the bundle's muscles (learned: from env_kwargs)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    vecnormalize_path: str | None = None
    source: str = "baseline"

    def valves(self, requested: Sequence[str]) -> list[str]:
        if self.kind == "baseline":
            return list(requested)
        return [v for v in requested if parse_env_id(str(self.env_id))[0] == v]

    def env_setup(self, valve: str) -> tuple[str, dict[str, Any]]:
        """(env id, env kwargs) of this policy on ``valve``, before the condition is set."""
        if self.kind == "baseline":
            # the baseline runs inside the env (residual mode, zero action): in
            # float64 on the same control grid, so it reproduces
            # orv-simulate exactly; orv_gym.baseline_policy.BaselinePolicy
            # (direct mode, float32 observations) agrees to ~1e-7 (tests)
            return versioned_env_id(valve, self.version), {"action_mode": "residual", "kth": self.kth,
                                                            "controller": self.controller, "units": self.units}
        return str(self.env_id), dict(self.env_kwargs)

    @property
    def n_units(self) -> int:
        """The muscles of the bundle this policy runs on."""
        return self.units if self.kind == "baseline" else int(self.env_kwargs.get("units", DEFAULT_UNITS))

    @property
    def env_version(self) -> str:
        """The env version this policy runs on."""
        return self.version if self.kind == "baseline" else parse_env_id(str(self.env_id))[1]

    @property
    def action_mode(self) -> str:
        if self.kind == "baseline":
            return "residual"
        return str(self.env_kwargs.get("action_mode", "direct"))

    @property
    def row_kth(self) -> float:
        return self.kth if self.kind == "baseline" else float(self.env_kwargs.get("kth", 1.0))

    @property
    def row_controller(self) -> str:
        """The baseline law in the row: the baseline's own, or the one under a learned residual/threshold policy."""
        return self.controller if self.kind == "baseline" else str(self.env_kwargs.get("controller", "corrected"))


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


def baseline_label(kth: float, controller: str = "corrected") -> str:
    parts = [] if controller == "corrected" else [f"controller={controller}"]
    if kth != 1.0:
        parts.append(f"kth={kth:g}")
    return "baseline" + (":" + ",".join(parts) if parts else "")


def baseline_spec(kth: float = 1.0, controller: str = "corrected", version: str = LATEST_VERSION,
                  units: int = DEFAULT_UNITS) -> PolicySpec:
    if not (isinstance(kth, (int, float)) and math.isfinite(kth) and 0.0 < kth <= 1.0):
        raise EvaluationError(f"baseline k_th must be in (0, 1], got {kth!r}")
    if controller not in CONTROLLER_LAWS:
        raise EvaluationError(f"baseline controller must be one of {', '.join(CONTROLLER_LAWS)}, got {controller!r}")
    if version not in VERSIONS:
        raise EvaluationError(f"env version must be one of {', '.join(sorted(VERSIONS))}, got {version!r}")
    if isinstance(units, bool) or not isinstance(units, int) or not 2 <= units <= MAX_UNITS:
        raise EvaluationError(f"units must be an integer in 2..{MAX_UNITS}, got {units!r}")
    return PolicySpec(label=baseline_label(float(kth), controller), kind="baseline", kth=float(kth),
                      controller=controller, version=version, units=units)


def env_version_of(specs: Sequence[PolicySpec], requested: str | None) -> str:
    """The env version the baselines run on: ``requested``, else the learned policies' (one version), else the latest.

    Every learned policy must be on that version: a table that mixed plants would compare nothing.
    """
    learned = sorted({s.env_version for s in specs if s.kind == "learned"})
    if requested is not None and requested not in VERSIONS:
        raise EvaluationError(f"--env-version must be one of {', '.join(sorted(VERSIONS))}, got {requested!r}")
    version = requested or (learned[0] if len(learned) == 1 else LATEST_VERSION)
    if learned and learned != [version]:
        raise EvaluationError(f"the policies were trained on env versions {', '.join(learned)} and the baselines "
                              f"would run on {version}: evaluate one env version at a time (--env-version)")
    return version


def units_of(specs: Sequence[PolicySpec], requested: int | None) -> int:
    """The bundle size the baselines run with: ``requested``, else the learned policies' (one size), else 2.

    Every learned policy must have that many muscles (its run's ``units`` env kwarg), for the same reason
    as :func:`env_version_of`.
    """
    learned = sorted({s.n_units for s in specs if s.kind == "learned"})
    if requested is not None and (isinstance(requested, bool) or not isinstance(requested, int)
                                  or not 2 <= requested <= MAX_UNITS):
        raise EvaluationError(f"--units must be an integer in 2..{MAX_UNITS}, got {requested!r}")
    units = requested or (learned[0] if len(learned) == 1 else DEFAULT_UNITS)
    if learned and learned != [units]:
        raise EvaluationError(f"the policies were trained with units = {', '.join(map(str, learned))} and the "
                              f"baselines would run with {units}: evaluate one bundle size at a time (--units)")
    return units


def parse_policy(text: str) -> PolicySpec:
    """A policy spec from the command line: ``baseline[:controller=LAW,kth=K]`` or a run folder / model ``.zip`` path.

    Only reads files (config.json); the model itself is checked by :func:`check_policy`.
    """
    text = text.strip()
    if not text:
        raise EvaluationError("empty policy spec")
    if text == "baseline" or text.startswith("baseline:"):
        kth, controller = 1.0, "corrected"
        for part in filter(None, text.split(":", 1)[1].split(",") if ":" in text else []):
            key, _, value = part.partition("=")
            key, value = key.strip(), value.strip()
            if key not in ("kth", "controller") or not value:
                raise EvaluationError(
                    f"policy spec {text!r}: expected baseline, baseline:kth=K, baseline:controller=LAW "
                    f"or baseline:controller=LAW,kth=K (LAW one of {', '.join(CONTROLLER_LAWS)})"
                )
            if key == "controller":
                controller = value
                continue
            try:
                kth = float(value)
            except ValueError:
                raise EvaluationError(f"policy spec {text!r}: k_th {value!r} is not a number") from None
        try:
            return baseline_spec(kth, controller)
        except EvaluationError as exc:
            raise EvaluationError(f"policy spec {text!r}: {exc}") from None
    return _learned_spec(Path(text))


SEEDS_MANIFEST = "seeds.json"  # a multi-seed root (orv_gym.sweeps.seeds): ROOT/seeds.json, ROOT/seed_<N>/
_BASELINE_KEYS = ("kth=", "controller=")


def split_policy_list(text: str) -> list[str]:
    """The comma list of ``--policies``, with a baseline's own ``,kth=K`` kept in its spec.

    ``baseline:controller=study,kth=0.8,runs/a`` -> ``["baseline:controller=study,kth=0.8", "runs/a"]``.
    """
    out: list[str] = []
    for token in (t.strip() for t in text.split(",")):
        if not token:
            continue
        if out and out[-1].startswith("baseline:") and token.startswith(_BASELINE_KEYS):
            out[-1] += "," + token
        else:
            out.append(token)
    return out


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


def _final_model(run: Path) -> Path:
    """A seed's final model (no selection on any evaluation), else the run folder's preferred one."""
    return run / "model.zip" if (run / "model.zip").is_file() else run


def parse_policies(text: str) -> list[PolicySpec]:
    """Every policy of a ``--policies`` list; a multi-seed root (``seeds.json``) stands for each of its seeds,
    labelled ``ROOT/seed_<N>`` (the group of the over-seeds statistics, :mod:`.over_seeds`).

    A seed is scored by its final model, ``model.zip`` (as the sweep's own summary does), so that its
    score rests on no choice made on any evaluation; a single run folder by ``best_model.zip`` first.
    """
    specs: list[PolicySpec] = []
    for token in split_policy_list(text):
        root = Path(token)
        if not token.startswith("baseline") and (root / SEEDS_MANIFEST).is_file():
            specs += [replace(_learned_spec(_final_model(run)), label=_run_label(run)) for run in seed_runs(root)]
        else:
            specs.append(parse_policy(token))
    return specs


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


def _run_label(folder: Path) -> str:
    """A run folder's label: its name, or ``ROOT/seed_<N>`` for a seed of a multi-seed root."""
    folder = folder.resolve()
    if (folder.parent / SEEDS_MANIFEST).is_file():
        return f"{folder.parent.name}/{folder.name}"
    return folder.name


def _learned_spec(path: Path) -> PolicySpec:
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
        label = _run_label(folder)
    else:
        if path.suffix.lower() != ".zip":
            raise EvaluationError(f"policy path {str(path)!r}: expected a run folder or a .zip model file")
        model, folder = path, path.parent
        label = f"{_run_label(folder)}/{path.stem}"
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


def unique_labels(specs: Sequence[PolicySpec]) -> list[PolicySpec]:
    out: list[PolicySpec] = []
    seen: dict[str, int] = {}
    for s in specs:
        n = seen.get(s.label, 0) + 1
        seen[s.label] = n
        out.append(s if n == 1 else replace(s, label=f"{s.label}#{n}"))
    return out


def evaluation_env_kwargs(spec: PolicySpec, valve: str, keep_randomization: bool = False,
                          extra: dict[str, Any] | None = None) -> tuple[str, dict[str, Any]]:
    """The env id and kwargs a roll-out of ``spec`` on ``valve`` uses (the condition is set per reset)."""
    env_id, kwargs = spec.env_setup(valve)
    for key in FORCED_ENV_KWARGS:
        kwargs.pop(key, None)
    if not keep_randomization:
        for key in RANDOMIZATION_ENV_KWARGS:
            kwargs.pop(key, None)
    if extra:
        kwargs.update(extra)
    return env_id, kwargs


def make_env(env_id: str, kwargs: dict[str, Any], conditions: Sequence[Condition]):
    """The env of a roll-out: its task ranges span ``conditions`` (each is then set per reset)."""
    import gymnasium as gym

    def span(values):
        lo, hi = min(values), max(values)
        return lo if lo == hi else (lo, hi)

    return gym.make(
        env_id,
        max_episode_steps=10**9,  # the roll-out stops at the end of the rise itself
        disable_env_checker=True,
        dtheta_deg=span([c.dtheta_deg for c in conditions]),
        mass_kg=span([c.mass_kg for c in conditions]),
        period_s=span([c.period_s for c in conditions]),
        **kwargs,
    )


def check_policy(spec: PolicySpec, valves: Sequence[str], conditions: Sequence[Condition],
                 keep_randomization: bool = False) -> list[str]:
    """Build the envs and (for a learned policy) load the model once; raise EvaluationError if anything fails.

    Returns the valves the policy is evaluated on.
    """
    use = spec.valves(valves)
    for valve in use:
        env_id, kwargs = evaluation_env_kwargs(spec, valve, keep_randomization)
        try:
            env = make_env(env_id, kwargs, conditions)
            for c in conditions:
                env.reset(seed=0, options={"dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "period_s": c.period_s})
            env.step(np.zeros(env.action_space.shape, dtype=np.float32))  # loads the step kernel before workers fork
        except Exception as exc:  # noqa: BLE001 - anything the env refuses is reported, naming the policy
            raise EvaluationError(f"policy {spec.source!r} on {env_id}: the environment refused its settings: "
                                  f"{one_line(exc)}") from None
        if spec.kind == "learned":
            act = _learned_actor(spec, env)  # raises EvaluationError naming the path
            del act
        env.close()
    return use


# ---------------------------------------------------------------------------
# actors: obs -> action, the same loop for every policy

Actor = Callable[[np.ndarray, bool], np.ndarray]
MODEL_CACHE: dict[tuple[str, str], Any] = {}


def _baseline_actor(spec: PolicySpec, env) -> Actor:
    if env.unwrapped.action_mode == "direct":
        from ..baseline_policy import BaselinePolicy

        policy = BaselinePolicy.from_env(env)
        memory: dict[str, Any] = {"state": None}

        def act(obs: np.ndarray, first: bool) -> np.ndarray:
            action, memory["state"] = policy.predict(
                obs, state=None if first else memory["state"], episode_start=np.array([first]), deterministic=True
            )
            return action

        return act
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    return lambda obs, first: zero


def _load_model(spec: PolicySpec):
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


def _learned_actor(spec: PolicySpec, env) -> Actor:
    from stable_baselines3.common.utils import check_for_correct_spaces

    from ..envs.settings import mismatch, settings_of

    model = _load_model(spec)
    differs = mismatch(settings_of(model.action_space), settings_of(env.action_space))
    if differs:
        raise EvaluationError(
            f"policy path {spec.model_path!r}: the model was trained in another env setting than "
            f"{spec.env_id} with env_kwargs {spec.env_kwargs}: {differs}"
        )
    try:
        check_for_correct_spaces(env, model.observation_space, model.action_space)
    except ValueError as exc:
        obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
        m_obs = getattr(model.observation_space, "shape", None)
        m_act = getattr(model.action_space, "shape", None)
        raise EvaluationError(
            f"policy path {spec.model_path!r}: the model's spaces (observation {m_obs}, action {m_act}) do not "
            f"match {spec.env_id} with its config.json env_kwargs (observation {obs_shape}, action {act_shape}): "
            f"{one_line(exc)}"
        ) from None
    normalize = None
    if spec.vecnormalize_path:
        try:
            from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

            venv = DummyVecEnv([lambda: env])  # only carries the spaces: never stepped
            vn = VecNormalize.load(spec.vecnormalize_path, venv)
        except Exception as exc:  # noqa: BLE001
            raise EvaluationError(
                f"policy path {spec.vecnormalize_path!r}: cannot load the VecNormalize statistics: {one_line(exc)}"
            ) from None
        vn.training = False
        vn.norm_reward = False
        normalize = vn.normalize_obs
    memory: dict[str, Any] = {"state": None}

    def act(obs: np.ndarray, first: bool) -> np.ndarray:
        o = normalize(obs) if normalize is not None else obs
        action, memory["state"] = model.predict(
            o, state=None if first else memory["state"], episode_start=np.array([first]), deterministic=True
        )
        return action

    return act


def make_actor(spec: PolicySpec, env) -> Actor:
    return _baseline_actor(spec, env) if spec.kind == "baseline" else _learned_actor(spec, env)
