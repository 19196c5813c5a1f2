"""Evaluation of policies (the study's baseline and trained SB3 models) over the condition grid.

Every policy - the baseline controller and any trained model - is scored by
the same roll-out through the Gymnasium environments (:func:`rollout`) and the
same metric code (:func:`episode_metrics`, built on :mod:`orv_gym.metrics`).
``evaluate.py`` is the command line on top of this module.

Policy specs (``parse_policy``):

* ``baseline`` / ``baseline:kth=0.8``: the study's controller. The env runs
  it itself (``action_mode="residual"``, ``kth=...``) and the policy sends
  zero actions, which reproduces ``python -m orv_gym.simulate`` exactly.
  :class:`agents.baseline.BaselinePolicy` acting through
  ``action_mode="direct"`` (the SB3 ``predict`` path) gives the same numbers
  to the float32 rounding of the observation it reads (tested).
* a run folder written by ``train.py`` (``config.json`` with ``algo``,
  ``env_id``, ``env_kwargs``; ``best_model.zip`` and/or ``model.zip``;
  optionally ``vecnormalize.pkl`` / ``best_vecnormalize.pkl``), or a ``.zip``
  model file inside such a folder. It is evaluated on the valve of its
  ``env_id`` only.

Work is spread over processes (:func:`run_jobs`): one job is a
(policy, valve, chunk of conditions); models are loaded inside the workers.
Nothing is written by this module except by the ``write_*`` / ``plot_*``
functions, which write atomically (temporary file in the same folder, then
``os.replace``).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import multiprocessing as mp
import os
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from . import metrics as M
from .params import LPM
from .simulation import PAPER_MASSES_KG, PAPER_RISES_DEG

VALVES = ("orv", "mvs")
VALVE_ENV_IDS = {"orv": "orv_gym/ORVArm-v0", "mvs": "orv_gym/MVSArm-v0"}
REFERENCE_CONDITION = (20.0, 2.2)  # the study's reference case: 20 deg rise, 2.2 kg
STUDY_PERIOD_S = 0.5
FINE_RISES_DEG = tuple(float(v) for v in np.round(np.arange(20.0, 45.0 + 1e-9, 2.5), 6))
FINE_MASSES_KG = tuple(float(v) for v in np.round(np.arange(1.0, 2.2 + 1e-9, 0.2), 6))
GRIDS = {
    "reference": ((REFERENCE_CONDITION[0],), (REFERENCE_CONDITION[1],)),
    "paper": (PAPER_RISES_DEG, PAPER_MASSES_KG),
    "fine": (FINE_RISES_DEG, FINE_MASSES_KG),
}
MODEL_FILES = ("best_model.zip", "model.zip")  # preferred first
TAUT_PRESSURE_PA = 1.0e3  # a muscle above this pressure has de-slacked (as tests/test_physics.py)
# env kwargs that the evaluation sets itself (the condition) or that make no sense here
FORCED_ENV_KWARGS = ("dtheta_deg", "mass_kg", "period_s", "render_mode")
RANDOMIZATION_ENV_KWARGS = ("obs_noise", "randomize")

CSV_COLUMNS = (
    "policy", "kind", "valve", "kth", "action_mode", "experiment", "qn_lpm",
    "dtheta_deg", "mass_kg", "period_s", "episodes",
    "iae", "iae_std", "efficiency", "dip_deg", "recruit_angle_deg", "recruit_angles_deg",
    "max_abs_error_deg", "final_error_deg", "dwell_s", "work_j", "energy_in_j", "status", "source",
)


class EvaluationError(ValueError):
    """A policy, path or setting that cannot be evaluated; the message names it."""


# ---------------------------------------------------------------------------
# conditions


@dataclass(frozen=True, order=True)
class Condition:
    dtheta_deg: float
    mass_kg: float
    period_s: float = STUDY_PERIOD_S

    @property
    def is_reference(self) -> bool:
        return (abs(self.dtheta_deg - REFERENCE_CONDITION[0]) < 1e-9
                and abs(self.mass_kg - REFERENCE_CONDITION[1]) < 1e-9
                and abs(self.period_s - STUDY_PERIOD_S) < 1e-9)

    def label(self) -> str:
        return f"{self.dtheta_deg:g} deg / {self.mass_kg:g} kg"


def make_grid(
    grid: str = "paper",
    dtheta_deg: Sequence[float] | None = None,
    mass_kg: Sequence[float] | None = None,
    period_s: float = STUDY_PERIOD_S,
) -> list[Condition]:
    """A named grid (``reference``, ``paper``, ``fine``), with either axis replaced by an explicit list."""
    if grid not in GRIDS:
        raise EvaluationError(f"unknown grid {grid!r}; choose one of {sorted(GRIDS)}")
    rises, masses = GRIDS[grid]
    rises = tuple(dtheta_deg) if dtheta_deg else rises
    masses = tuple(mass_kg) if mass_kg else masses
    for name, values in (("dtheta_deg", rises), ("mass_kg", masses), ("period_s", (period_s,))):
        for v in values:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise EvaluationError(f"{name} values must be finite numbers > 0, got {v!r}")
    seen: dict[Condition, None] = {}
    for r in rises:
        for m in masses:
            seen.setdefault(Condition(float(r), float(m), float(period_s)), None)
    return list(seen)


# ---------------------------------------------------------------------------
# policy specs


@dataclass(frozen=True)
class PolicySpec:
    """What a worker needs to rebuild a policy (picklable: no model objects)."""

    label: str
    kind: str  # "baseline" | "learned"
    kth: float = 1.0
    model_path: str | None = None
    algo: str | None = None
    env_id: str | None = None  # learned: the run's env id
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    vecnormalize_path: str | None = None
    source: str = "baseline"

    def valves(self, requested: Sequence[str]) -> list[str]:
        if self.kind == "baseline":
            return list(requested)
        return [v for v in requested if VALVE_ENV_IDS[v] == _canonical_env_id(self.env_id)]

    def env_setup(self, valve: str) -> tuple[str, dict[str, Any]]:
        """(env id, env kwargs) of this policy on ``valve``, before the condition is set."""
        if self.kind == "baseline":
            # the baseline runs inside the env (residual mode, zero action): in
            # float64 on the same control grid, so it reproduces
            # python -m orv_gym.simulate exactly; agents.baseline.BaselinePolicy
            # (direct mode, float32 observations) agrees to ~1e-7 (tests)
            return VALVE_ENV_IDS[valve], {"action_mode": "residual", "kth": self.kth}
        return str(self.env_id), dict(self.env_kwargs)

    @property
    def action_mode(self) -> str:
        if self.kind == "baseline":
            return "residual"
        return str(self.env_kwargs.get("action_mode", "direct"))

    @property
    def row_kth(self) -> float:
        return self.kth if self.kind == "baseline" else float(self.env_kwargs.get("kth", 1.0))


def _canonical_env_id(env_id: str | None) -> str:
    text = str(env_id)
    return text.split(":", 1)[1] if text.startswith("orv_gym:") else text


def baseline_label(kth: float) -> str:
    return "baseline" if kth == 1.0 else f"baseline:kth={kth:g}"


def baseline_spec(kth: float = 1.0) -> PolicySpec:
    if not (isinstance(kth, (int, float)) and math.isfinite(kth) and 0.0 < kth <= 1.0):
        raise EvaluationError(f"baseline k_th must be in (0, 1], got {kth!r}")
    return PolicySpec(label=baseline_label(float(kth)), kind="baseline", kth=float(kth))


def algorithm_class(algo: str) -> type:
    """The SB3 (or sb3_contrib) class named ``algo`` (case-insensitive)."""
    import stable_baselines3 as sb3

    classes: dict[str, type] = {}
    for module in (sb3,):
        for name in ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3"):
            if hasattr(module, name):
                classes[name.lower()] = getattr(module, name)
    try:
        import sb3_contrib

        for name in ("ARS", "CrossQ", "QRDQN", "RecurrentPPO", "TQC", "TRPO", "MaskablePPO"):
            if hasattr(sb3_contrib, name):
                classes[name.lower()] = getattr(sb3_contrib, name)
    except ImportError:
        pass
    key = str(algo).lower()
    if key not in classes:
        raise EvaluationError(f"unknown algo {algo!r}; known: {sorted(classes)}")
    return classes[key]


def parse_policy(text: str) -> PolicySpec:
    """A policy spec from the command line: ``baseline[:kth=K]`` or a run folder / model ``.zip`` path.

    Only reads files (config.json); the model itself is checked by :func:`check_policy`.
    """
    text = text.strip()
    if not text:
        raise EvaluationError("empty policy spec")
    if text == "baseline" or text.startswith("baseline:"):
        kth = 1.0
        for part in filter(None, text.split(":", 1)[1].split(",") if ":" in text else []):
            key, _, value = part.partition("=")
            if key.strip() != "kth" or not value:
                raise EvaluationError(f"policy spec {text!r}: expected baseline or baseline:kth=K")
            try:
                kth = float(value)
            except ValueError:
                raise EvaluationError(f"policy spec {text!r}: k_th {value!r} is not a number") from None
        try:
            return baseline_spec(kth)
        except EvaluationError as exc:
            raise EvaluationError(f"policy spec {text!r}: {exc}") from None
    return _learned_spec(Path(text))


def _learned_spec(path: Path) -> PolicySpec:
    if not path.exists():
        raise EvaluationError(f"policy path {str(path)!r} does not exist")
    if path.is_dir():
        folder = path
        model = next((folder / n for n in MODEL_FILES if (folder / n).is_file()), None)
        if model is None:
            raise EvaluationError(
                f"policy path {str(path)!r}: run folder holds neither {' nor '.join(MODEL_FILES)}"
            )
        label = folder.resolve().name
    else:
        if path.suffix.lower() != ".zip":
            raise EvaluationError(f"policy path {str(path)!r}: expected a run folder or a .zip model file")
        model, folder = path, path.parent
        label = f"{folder.resolve().name}/{path.stem}"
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
    if _canonical_env_id(env_id) not in VALVE_ENV_IDS.values():
        raise EvaluationError(
            f"policy path {str(path)!r}: env_id {env_id!r} is not one of {sorted(VALVE_ENV_IDS.values())}"
        )
    # the statistics saved with the model: best_model.zip <-> best_vecnormalize.pkl (train.py), else vecnormalize.pkl
    candidates = ([folder / "best_vecnormalize.pkl"] if model.stem == "best_model" else []) + [
        folder / "vecnormalize.pkl"
    ]
    vecnorm = next((c for c in candidates if c.is_file()), None)
    return PolicySpec(
        label=label, kind="learned", model_path=str(model), algo=algo, env_id=_canonical_env_id(env_id),
        env_kwargs=dict(env_kwargs), vecnormalize_path=None if vecnorm is None else str(vecnorm),
        source=str(model),
    )


def unique_labels(specs: Sequence[PolicySpec]) -> list[PolicySpec]:
    out, seen = [], {}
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


def _make_env(env_id: str, kwargs: dict[str, Any], conditions: Sequence[Condition]):
    import gymnasium as gym

    import orv_gym  # noqa: F401  (registers the ids)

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
            env = _make_env(env_id, kwargs, conditions)
            for c in conditions:
                env.reset(seed=0, options={"dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "period_s": c.period_s})
            env.step(np.zeros(env.action_space.shape, dtype=np.float32))  # loads the step kernel before workers fork
        except Exception as exc:  # noqa: BLE001 - anything the env refuses is reported, naming the policy
            raise EvaluationError(f"policy {spec.source!r} on {env_id}: the environment refused its settings: "
                                  f"{_one_line(exc)}") from None
        if spec.kind == "learned":
            act = _learned_actor(spec, env)  # raises EvaluationError naming the path
            del act
        env.close()
    return use


# ---------------------------------------------------------------------------
# actors: obs -> action, the same loop for every policy

Actor = Callable[[np.ndarray, bool], np.ndarray]
_MODEL_CACHE: dict[tuple[str, str], Any] = {}


def _baseline_actor(spec: PolicySpec, env) -> Actor:
    if env.unwrapped.action_mode == "direct":
        from agents.baseline import BaselinePolicy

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
    if key in _MODEL_CACHE:
        return _MODEL_CACHE[key]
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    try:
        cls = algorithm_class(spec.algo)
    except EvaluationError as exc:
        raise EvaluationError(f"policy path {spec.model_path!r}: {exc} (config.json \"algo\")") from None
    try:
        model = cls.load(spec.model_path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - a corrupt zip raises anything from zipfile to torch
        raise EvaluationError(
            f"policy path {spec.model_path!r}: cannot load it as a {cls.__name__} model: {_one_line(exc)}"
        ) from None
    _MODEL_CACHE[key] = model
    return model


def _learned_actor(spec: PolicySpec, env) -> Actor:
    model = _load_model(spec)
    obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
    m_obs = getattr(model.observation_space, "shape", None)
    m_act = getattr(model.action_space, "shape", None)
    if m_obs != obs_shape or m_act != act_shape:
        raise EvaluationError(
            f"policy path {spec.model_path!r}: the model's spaces (observation {m_obs}, action {m_act}) do not "
            f"match {spec.env_id} with its config.json env_kwargs (observation {obs_shape}, action {act_shape})"
        )
    normalize = None
    if spec.vecnormalize_path:
        try:
            from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

            venv = DummyVecEnv([lambda: env])  # only carries the spaces: never stepped
            vn = VecNormalize.load(spec.vecnormalize_path, venv)
        except Exception as exc:  # noqa: BLE001
            raise EvaluationError(
                f"policy path {spec.vecnormalize_path!r}: cannot load the VecNormalize statistics: {_one_line(exc)}"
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


# ---------------------------------------------------------------------------
# roll-out and metrics


@dataclass
class Episode:
    """The sampled series of one roll-out (agent-step instants) and the exact ledgers."""

    time: np.ndarray
    reference: np.ndarray
    angle: np.ndarray
    recruitment: np.ndarray  # aligned with ``time`` (see rollout)
    muscle_pressures: np.ndarray  # (T, n)
    iae: float  # sum of the env's per-step trapezoids: exact on the control grid
    work_j: float
    energy_in_j: float
    status: str
    period_s: float


def rollout(env, act: Actor, condition: Condition, seed: int) -> Episode:
    """One deterministic episode on ``condition``, recorded until the end of the rise.

    Per sample (reset, then every agent step): ``time_s``, ``reference_rad``,
    ``angle_rad``, ``muscle_pressures_pa`` from the info, and the baseline's
    recruitment state at that instant from the observation (its documented
    ``k / units`` entry, third from last). The info's ``recruitment_state`` is
    the state of the step's last control instant, one control period before
    the sample it comes with; the observation's is the sample's own, so the
    series is the one :func:`orv_gym.simulation.simulate_arm` records, for any
    ``agent_dt``. IAE, work and E_in are the sums of the env's exact per-step
    values over [0, T].
    """
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options={
        "dtheta_deg": condition.dtheta_deg, "mass_kg": condition.mass_kg, "period_s": condition.period_s,
    })
    period = condition.period_s
    t = [info["time_s"]]
    ref = [info["reference_rad"]]
    ang = [info["angle_rad"]]
    n_units = base.n_units
    rec = [_recruitment_from_obs(obs, n_units)]
    pres = [np.asarray(info["muscle_pressures_pa"], dtype=float)]
    iae = work = e_in = 0.0
    status = "ok"
    first = True
    while True:
        action = act(obs, first)
        first = False
        t_start = t[-1]
        obs, _reward, terminated, truncated, info = env.step(action)
        if t_start < period - 1e-9:  # the study's window [0, T]
            iae += info["step_iae_rad_s"]
            work += info["work_j"]
            e_in += info["energy_in_j"]
        t.append(info["time_s"])
        ref.append(info["reference_rad"])
        ang.append(info["angle_rad"])
        rec.append(_recruitment_from_obs(obs, n_units))
        pres.append(np.asarray(info["muscle_pressures_pa"], dtype=float))
        if terminated:
            status = info.get("status", "terminated")
            break
        if truncated or info["time_s"] >= period - 1e-9:
            break
    recruitment = np.asarray(rec, dtype=np.int64)
    return Episode(
        time=np.asarray(t, dtype=float), reference=np.asarray(ref, dtype=float), angle=np.asarray(ang, dtype=float),
        recruitment=recruitment, muscle_pressures=np.vstack(pres), iae=float(iae), work_j=float(work),
        energy_in_j=float(e_in), status=status, period_s=period,
    )


def _recruitment_from_obs(obs: np.ndarray, n_units: int) -> int:
    """The baseline's recruitment state k from the observation's ``k / units`` entry."""
    return int(round(float(obs[-3]) * n_units))


def dwell_s(time: np.ndarray, recruitment: np.ndarray, pressures: np.ndarray) -> float | None:
    """Time from the first recruitment until the newly recruited muscle is taut (> 1 kPa); 0 if it already was."""
    events = M.recruitment_events(time, recruitment)
    if not events:
        return None
    i = events[0]
    unit = int(recruitment[i]) - 1
    if unit >= pressures.shape[1]:
        return None
    taut = np.nonzero(pressures[i:, unit] > TAUT_PRESSURE_PA)[0]
    return None if taut.size == 0 else float(time[i + taut[0]] - time[i])


def episode_metrics(ep: Episode) -> dict[str, Any]:
    """The study's metrics of one episode: orv_gym.metrics on the sampled series, IAE and energies exact."""
    t_end = min(ep.period_s, float(ep.time[-1]))
    m = M.tracking_metrics(ep.time, ep.reference, ep.angle, ep.recruitment, ep.work_j, ep.energy_in_j, t_end)
    m["iae"] = ep.iae
    m["dwell_s"] = dwell_s(ep.time, ep.recruitment, ep.muscle_pressures)
    m["status"] = ep.status
    return m


def _mean(values: Iterable[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(vals)) if vals else None


def average_metrics(per_episode: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Episode metrics averaged (None-valued entries left out); recruitment angles of the first episode."""
    first = per_episode[0]
    iaes = [m["iae"] for m in per_episode]
    statuses = sorted({m["status"] for m in per_episode})
    firsts = [m["recruit_angles_deg"][0] if m["recruit_angles_deg"] else None for m in per_episode]
    return {
        "episodes": len(per_episode),
        "iae": float(np.mean(iaes)),
        "iae_std": float(np.std(iaes)),
        "efficiency": _mean(m["efficiency"] for m in per_episode),
        "dip_deg": _mean(m["dip_deg"] for m in per_episode),
        "recruit_angle_deg": _mean(firsts),
        "recruit_angles_deg": list(first["recruit_angles_deg"]),
        "max_abs_error_deg": _mean(m["max_abs_error_deg"] for m in per_episode),
        "final_error_deg": _mean(m["final_error_deg"] for m in per_episode),
        "dwell_s": _mean(m["dwell_s"] for m in per_episode),
        "work_j": _mean(m["work_j"] for m in per_episode),
        "energy_in_j": _mean(m["energy_in_j"] for m in per_episode),
        "status": "ok" if statuses == ["ok"] else ";".join(s for s in statuses if s != "ok"),
    }


# ---------------------------------------------------------------------------
# jobs


@dataclass(frozen=True)
class Job:
    spec: PolicySpec
    valve: str
    conditions: tuple[Condition, ...]
    episodes: int = 1
    seed: int = 0
    experiment: str = "grid"
    env_extra: dict[str, Any] = field(default_factory=dict)
    keep_randomization: bool = False
    trajectories_for: tuple[Condition, ...] = ()


@dataclass
class JobResult:
    rows: list[dict[str, Any]]
    trajectories: list[dict[str, Any]]
    wall_s: float


def run_job(job: Job) -> JobResult:
    """Evaluate one (policy, valve, conditions) job; runs inside a worker process."""
    started = time.perf_counter()
    env_id, kwargs = evaluation_env_kwargs(job.spec, job.valve, job.keep_randomization, job.env_extra)
    env = _make_env(env_id, kwargs, job.conditions)
    act = make_actor(job.spec, env)
    base = env.unwrapped
    qn = base.nominal.valve.nominal_flow_m3_s / LPM
    rows, trajectories = [], []
    for c in job.conditions:
        episodes = [rollout(env, act, c, job.seed + e) for e in range(job.episodes)]
        metrics = average_metrics([episode_metrics(ep) for ep in episodes])
        rows.append({
            "policy": job.spec.label, "kind": job.spec.kind, "valve": job.valve, "kth": job.spec.row_kth,
            "action_mode": job.spec.action_mode, "experiment": job.experiment, "qn_lpm": round(qn, 9),
            "dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "period_s": c.period_s,
            **metrics, "source": job.spec.source,
        })
        if c in job.trajectories_for:
            ep = episodes[0]
            trajectories.append({
                "policy": job.spec.label, "valve": job.valve, "kth": job.spec.row_kth, "experiment": job.experiment,
                "qn_lpm": round(qn, 9), "condition": c, "time": ep.time, "reference": ep.reference,
                "angle": ep.angle, "recruitment": ep.recruitment, "muscle_pressures": ep.muscle_pressures,
            })
    env.close()
    return JobResult(rows, trajectories, time.perf_counter() - started)


def make_jobs(specs: Sequence[tuple[PolicySpec, Sequence[str]]], conditions: Sequence[Condition], *,
              episodes: int = 1, seed: int = 0, workers: int = 1, experiment: str = "grid",
              env_extra: dict[str, Any] | None = None, keep_randomization: bool = False,
              trajectories_for: Sequence[Condition] = ()) -> list[Job]:
    """One job per (policy, valve, chunk of conditions), about four jobs per worker in all."""
    pairs = [(s, v) for s, valves in specs for v in valves]
    if not pairs:
        return []
    per_pair = max(1, math.ceil(4 * workers / len(pairs)))
    size = max(1, math.ceil(len(conditions) / per_pair))
    jobs = []
    for spec, valve in pairs:
        for i in range(0, len(conditions), size):
            chunk = tuple(conditions[i:i + size])
            jobs.append(Job(spec, valve, chunk, episodes, seed, experiment, dict(env_extra or {}),
                            keep_randomization, tuple(c for c in chunk if c in trajectories_for)))
    return jobs


def _worker_init() -> None:
    """Each worker loads its own models (from the specs) and runs torch on one thread."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    _MODEL_CACHE.clear()
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


class Progress:
    """A counter on stderr: 'label: done/total episodes (pct%)'."""

    def __init__(self, total: int, label: str = "evaluate", stream=None, enabled: bool = True) -> None:
        self.total, self.done, self.label = total, 0, label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and total > 0
        self.started = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_pct = -1

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        pct = int(100 * self.done / self.total)
        if not self.tty and pct < 100 and pct - self._last_pct < 10:
            return
        self._last_pct = pct
        end = "" if self.tty and self.done < self.total else "\n"
        print(f"\r{self.label}: {self.done}/{self.total} episodes ({pct}%) "
              f"{time.perf_counter() - self.started:.1f} s", end=end, file=self.stream, flush=True)


def run_jobs(jobs: Sequence[Job], workers: int | None = None, progress: bool = True,
             extra: Sequence[tuple[Callable, tuple]] = ()) -> tuple[list[JobResult], list[Any]]:
    """Run the jobs on a process pool (every core by default); results in job order.

    ``extra``: further (function, args) calls to run on the same pool (e.g. the bench).
    Workers are forked where the platform can (they start at once with the
    compiled model and the imports of this process; each still loads its own
    models from the specs, torch limited to one thread, so no OpenMP state of
    this process is used in them), spawned elsewhere.
    """
    workers = workers or os.cpu_count() or 1
    total = sum(len(j.conditions) * j.episodes for j in jobs)
    bar = Progress(total, enabled=progress)
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    if workers <= 1 or len(jobs) + len(extra) <= 1:
        results = []
        for j in jobs:
            results.append(run_job(j))
            bar.update(len(j.conditions) * j.episodes)
        return results, [f(*a) for f, a in extra]
    ctx = mp.get_context(method)
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs) + len(extra)), mp_context=ctx,
                             initializer=_worker_init) as pool:
        futures = {pool.submit(run_job, j): i for i, j in enumerate(jobs)}
        extra_futures = [pool.submit(f, *a) for f, a in extra]
        results: list[JobResult | None] = [None] * len(jobs)
        pending = set(futures) | set(extra_futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                exc = fut.exception()
                if exc is not None:
                    for other in pending:
                        other.cancel()
                    raise exc
                if fut in futures:
                    i = futures[fut]
                    results[i] = fut.result()
                    bar.update(len(jobs[i].conditions) * jobs[i].episodes)
        return [r for r in results if r is not None], [f.result() for f in extra_futures]


# ---------------------------------------------------------------------------
# tables


def _fmt(value: Any, spec: str = ".5g") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:{spec}}"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _pairs(rows: Sequence[dict]) -> list[tuple[str, str]]:
    out: dict[tuple[str, str], None] = {}
    for r in rows:
        out.setdefault((r["policy"], r["valve"]), None)
    return list(out)


def _conditions(rows: Sequence[dict]) -> list[tuple[float, float]]:
    return sorted({(r["dtheta_deg"], r["mass_kg"]) for r in rows})


def averaged(rows: Sequence[dict]) -> list[dict[str, Any]]:
    """Per (policy, valve): mean IAE and efficiency over the conditions, vs the same valve's k_th = 1 baseline."""
    out = []
    for policy, valve in _pairs(rows):
        sel = [r for r in rows if r["policy"] == policy and r["valve"] == valve]
        base = {(r["dtheta_deg"], r["mass_kg"]): r for r in rows
                if r["policy"] == "baseline" and r["valve"] == valve}
        mean_iae = float(np.mean([r["iae"] for r in sel]))
        mean_eff = _mean(r["efficiency"] for r in sel)
        ratio = eff_diff = None
        matched = [(r, base[(r["dtheta_deg"], r["mass_kg"])]) for r in sel if (r["dtheta_deg"], r["mass_kg"]) in base]
        if len(matched) == len(sel) and sel:
            b_iae = float(np.mean([b["iae"] for _, b in matched]))
            b_eff = _mean(b["efficiency"] for _, b in matched)
            ratio = mean_iae / b_iae if b_iae > 0 else None
            eff_diff = None if (mean_eff is None or b_eff is None) else mean_eff - b_eff
        out.append({
            "policy": policy, "valve": valve, "kind": sel[0]["kind"], "kth": sel[0]["kth"],
            "conditions": len(sel), "failures": sum(r["status"] != "ok" for r in sel),
            "mean_iae": mean_iae, "mean_efficiency": mean_eff, "iae_ratio": ratio, "efficiency_diff": eff_diff,
        })
    return out


def averaged_table(rows: Sequence[dict]) -> str:
    body = [
        (a["policy"], a["valve"].upper(), _fmt(a["kth"], "g"), a["conditions"], a["failures"],
         _fmt(a["mean_iae"]), _fmt(a["mean_efficiency"], ".4f"), _fmt(a["iae_ratio"], ".3f"),
         _fmt(a["efficiency_diff"], "+.4f"))
        for a in averaged(rows)
    ]
    return markdown_table(
        ("policy", "valve", "k_th", "conditions", "failures", "mean IAE (rad s)", "mean efficiency",
         "IAE / baseline", "efficiency - baseline"), body)


def per_condition_table(rows: Sequence[dict]) -> str:
    pairs = _pairs(rows)
    index = {(r["policy"], r["valve"], r["dtheta_deg"], r["mass_kg"]): r for r in rows}
    header = ["dtheta (deg)", "mass (kg)"]
    for p, v in pairs:
        header += [f"{p} {v.upper()} IAE", f"{p} {v.upper()} eff"]
    body = []
    for d, m in _conditions(rows):
        line = [f"{d:g}", f"{m:g}"]
        for p, v in pairs:
            r = index.get((p, v, d, m))
            flag = "" if r is None or r["status"] == "ok" else " (!)"
            line += [_fmt(r["iae"]) + flag if r else "-", _fmt(r["efficiency"], ".4f") if r else "-"]
        body.append(line)
    return markdown_table(header, body)


def kth_table(rows: Sequence[dict]) -> str:
    """Baseline rows by k_th and valve: means over the grid, and the reference case if evaluated."""
    base = [r for r in rows if r["kind"] == "baseline"]
    kths = sorted({r["kth"] for r in base}, reverse=True)
    valves = [v for v in VALVES if any(r["valve"] == v for r in base)]
    has_ref = any(Condition(r["dtheta_deg"], r["mass_kg"], r["period_s"]).is_reference for r in base)
    header = ["k_th"]
    for v in valves:
        header += [f"{v.upper()} mean IAE", f"{v.upper()} mean eff", f"{v.upper()} IAE / k_th=1"]
        if has_ref:
            header += [f"{v.upper()} ref IAE", f"{v.upper()} ref dip (deg)"]
    body = []
    for k in kths:
        line = [f"{k:g}"]
        for v in valves:
            sel = [r for r in base if r["kth"] == k and r["valve"] == v]
            one = [r for r in base if r["kth"] == 1.0 and r["valve"] == v]
            mi = _mean(r["iae"] for r in sel)
            m1 = _mean(r["iae"] for r in one)
            line += [_fmt(mi), _fmt(_mean(r["efficiency"] for r in sel), ".4f"),
                     _fmt(mi / m1 if (mi is not None and m1) else None, ".3f")]
            if has_ref:
                ref = next((r for r in sel if Condition(r["dtheta_deg"], r["mass_kg"], r["period_s"]).is_reference),
                           None)
                line += [_fmt(ref["iae"]) if ref else "-", _fmt(ref["dip_deg"], ".3f") if ref else "-"]
        body.append(line)
    return markdown_table(header, body)


def summary_markdown(rows: Sequence[dict], notes: Sequence[str] = (), title: str = "Evaluation summary",
                     command: str = "", figures: Sequence[str] = ()) -> str:
    parts = [f"# {title}", ""]
    if command:
        parts += [f"Command: `{command}`", ""]
    conds = _conditions(rows)
    parts += [
        f"{len(conds)} condition(s) x {len(_pairs(rows))} policy/valve pair(s); T = "
        f"{', '.join(sorted({format(r['period_s'], 'g') for r in rows}))} s. IAE in rad s over [0, T] "
        "(the env's per-step trapezoids summed), efficiency = bundle work / E_in. "
        "(!) marks a roll-out that ended early (physical failure).",
        "",
    ]
    for n in notes:
        parts.append(f"* {n}")
    if notes:
        parts.append("")
    parts += ["## Averaged over the conditions", "",
              "IAE / baseline: mean IAE over the mean IAE of the same valve's k_th = 1 baseline on the same "
              "conditions; efficiency - baseline: the difference of the mean efficiencies.", "",
              averaged_table(rows), ""]
    base_kths = {r["kth"] for r in rows if r["kind"] == "baseline"}
    if len(base_kths) > 1:
        parts += ["## Baseline by k_th", "", kth_table(rows), ""]
    parts += ["## Per condition", "", per_condition_table(rows), ""]
    if figures:
        parts += ["## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in figures] + [""]
    return "\n".join(parts)


# ---------------------------------------------------------------------------
# writing (atomic)


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (list, tuple)):
        return ";".join(repr(float(v)) for v in value)
    return str(value)


def csv_text(rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        writer.writerow([_csv_value(r.get(c)) for c in CSV_COLUMNS])
    return buf.getvalue()


def atomic_write_text(path: str | Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)  # mkstemp makes it private
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def save_figure(fig, path: str | Path) -> None:
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)


# ---------------------------------------------------------------------------
# plots


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trajectories(trajectories: Sequence[dict], path: str | Path, title: str) -> None:
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    drawn_ref = False
    for i, tr in enumerate(trajectories):
        lab = f"{tr['policy']} {tr['valve'].upper()}"
        if tr.get("experiment") == "qn_sweep":
            lab += f" Q_N {tr['qn_lpm']:g} l/min"
        if not drawn_ref:
            axes[0].plot(tr["time"], np.degrees(tr["reference"]), "k--", lw=1.2, label="reference")
            drawn_ref = True
        axes[0].plot(tr["time"], np.degrees(tr["angle"]), color=f"C{i % 10}", lw=1.1, label=lab)
        axes[1].plot(tr["time"], np.degrees(tr["reference"] - tr["angle"]), color=f"C{i % 10}", lw=1.1)
        axes[2].step(tr["time"], tr["recruitment"] + 0.03 * i, where="post", color=f"C{i % 10}", lw=1.1)
    axes[0].set_ylabel("angle (deg)")
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_title(title)
    axes[1].set_ylabel("error ref - angle (deg)")
    axes[1].axhline(0, color="0.6", lw=0.8)
    axes[2].set_ylabel("recruitment state")
    axes[2].set_xlabel("time (s)")
    fig.tight_layout()
    save_figure(fig, path)


def plot_iae_heatmaps(rows: Sequence[dict], path: str | Path) -> bool:
    pairs = _pairs(rows)
    rises = sorted({r["dtheta_deg"] for r in rows})
    masses = sorted({r["mass_kg"] for r in rows})
    if len(rises) * len(masses) < 2:
        return False
    plt = _plt()
    cols = min(len(pairs), 3)
    nrows = math.ceil(len(pairs) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.6 * nrows), squeeze=False)
    for ax in axes.flat[len(pairs):]:
        ax.set_visible(False)
    for ax, (p, v) in zip(axes.flat, pairs):
        grid = np.full((len(rises), len(masses)), np.nan)
        for r in rows:
            if r["policy"] == p and r["valve"] == v:
                grid[rises.index(r["dtheta_deg"]), masses.index(r["mass_kg"])] = r["iae"]
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses], fontsize=7)
        ax.set_yticks(range(len(rises)), [f"{d:g}" for d in rises], fontsize=7)
        ax.set_xlabel("tip mass (kg)")
        ax.set_ylabel("rise (deg)")
        ax.set_title(f"IAE (rad s): {p} {v.upper()}", fontsize=9)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    save_figure(fig, path)
    return True


def plot_vs_kth(rows: Sequence[dict], path: str | Path) -> bool:
    base = [r for r in rows if r["kind"] == "baseline"]
    kths = sorted({r["kth"] for r in base})
    if len(kths) < 2:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for i, v in enumerate(v for v in VALVES if any(r["valve"] == v for r in base)):
        mean_iae = [_mean(r["iae"] for r in base if r["valve"] == v and r["kth"] == k) for k in kths]
        mean_eff = [_mean(r["efficiency"] for r in base if r["valve"] == v and r["kth"] == k) for k in kths]
        axes[0].plot(kths, mean_iae, "o-", color=f"C{i}", label=f"{v.upper()} mean over grid")
        axes[1].plot(kths, [np.nan if e is None else e for e in mean_eff], "o-", color=f"C{i}",
                     label=f"{v.upper()} mean over grid")
        ref = [next((r for r in base if r["valve"] == v and r["kth"] == k
                     and Condition(r["dtheta_deg"], r["mass_kg"], r["period_s"]).is_reference), None) for k in kths]
        if all(r is not None for r in ref) and len({(r["dtheta_deg"], r["mass_kg"]) for r in base}) > 1:
            axes[0].plot(kths, [r["iae"] for r in ref], "s--", color=f"C{i}", label=f"{v.upper()} reference case")
            axes[1].plot(kths, [np.nan if r["efficiency"] is None else r["efficiency"] for r in ref], "s--",
                         color=f"C{i}", label=f"{v.upper()} reference case")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("k_th")
    axes[0].set_ylabel("IAE (rad s)")
    axes[1].set_xlabel("k_th")
    axes[1].set_ylabel("efficiency")
    for ax in axes:
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("Baseline: IAE and efficiency against the priming threshold k_th")
    fig.tight_layout()
    save_figure(fig, path)
    return True


def plot_efficiency_vs_iae(rows: Sequence[dict], path: str | Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    for i, (p, v) in enumerate(_pairs(rows)):
        sel = [r for r in rows if r["policy"] == p and r["valve"] == v and r["efficiency"] is not None]
        if not sel:
            continue
        x = [r["iae"] for r in sel]
        y = [r["efficiency"] for r in sel]
        ax.scatter(x, y, s=12, alpha=0.45, color=f"C{i % 10}")
        ax.scatter([np.mean(x)], [np.mean(y)], s=90, marker="*", color=f"C{i % 10}", edgecolor="k",
                   label=f"{p} {v.upper()} (star: mean)")
    ax.set_xscale("log")
    ax.set_xlabel("IAE (rad s)")
    ax.set_ylabel("efficiency")
    ax.set_title("Efficiency against IAE (dots: conditions)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def trajectory_condition(conditions: Sequence[Condition]) -> Condition:
    """The reference case if it is on the grid, else the grid's first condition."""
    return next((c for c in conditions if c.is_reference), conditions[0])


def write_plots(rows: Sequence[dict], trajectories: Sequence[dict], folder: str | Path,
                prefix: str = "") -> list[Path]:
    folder = Path(folder)
    written = []
    if trajectories:
        c = trajectories[0]["condition"]
        what = "reference case" if c.is_reference else "condition"
        p = folder / f"{prefix}trajectories.png"
        plot_trajectories(trajectories, p, f"{what}: {c.label()} in {c.period_s:g} s")
        written.append(p)
    p = folder / f"{prefix}iae_heatmaps.png"
    if plot_iae_heatmaps(rows, p):
        written.append(p)
    p = folder / f"{prefix}iae_efficiency_vs_kth.png"
    if plot_vs_kth(rows, p):
        written.append(p)
    p = folder / f"{prefix}efficiency_vs_iae.png"
    plot_efficiency_vs_iae(rows, p)
    written.append(p)
    return written


# ---------------------------------------------------------------------------
# the study's parametric studies with the baseline (``evaluate.py --study paper``)


def run_bench() -> dict[str, Any]:
    """The bench validation experiment; returns its metrics, the muscle-1 dip and the sampled series."""
    from .params import preset
    from .simulation import simulate_bench

    params = preset("bench")
    result = simulate_bench(params)
    tr = result.trajectory
    p1, p2, ps = tr.muscle_pressures[:, 0], tr.muscle_pressures[:, 1], tr.supply_pressure
    w = params.valve.rated_stroke_m
    first = [int(np.argmax(p > 0.5 * p[-1])) for p in (p1, p2)]
    i_open = int(np.argmax(tr.spool[:, 0] > 2 * w))  # port 2 starts to open to supply at s = 2w
    window = slice(i_open, min(i_open + 500, len(p1)))
    out = dict(result.metrics)
    out.update({
        "status": result.status,
        "supply_start_kpa": float(ps[0] / 1e3),
        "supply_min_while_m1_fills_kpa": float(ps[: first[0] + 200].min() / 1e3),
        "port2_opens_s": float(tr.time[i_open]),
        "muscle1_before_port2_kpa": float(p1[i_open - 1] / 1e3),
        "muscle1_dip_after_port2_kpa": float((p1[i_open - 1] - p1[window].min()) / 1e3),
        "supply_dip_after_port2_kpa": float((ps[i_open - 1] - ps[window].min()) / 1e3),
        "sequential": bool(0 < first[0] < first[1]),
        "result": result,
    })
    return out


def _one_line(message: object) -> str:
    return " ".join(str(message).split())


def _is_ref(r: dict) -> bool:
    return Condition(r["dtheta_deg"], r["mass_kg"], r["period_s"]).is_reference


def _pick(rows: Sequence[dict], **match) -> list[dict]:
    return [r for r in rows if all(r.get(k) == v for k, v in match.items())]


def plot_efficiency_maps(rows: Sequence[dict], path: str | Path) -> bool:
    """ORV and MVS efficiency over the grid and their difference (k_th = 1 baselines)."""
    rises = sorted({r["dtheta_deg"] for r in rows})
    masses = sorted({r["mass_kg"] for r in rows})
    if len(rises) * len(masses) < 2:
        return False
    plt = _plt()
    grids = {}
    for v in VALVES:
        g = np.full((len(rises), len(masses)), np.nan)
        for r in _pick(rows, valve=v):
            if r["efficiency"] is not None:
                g[rises.index(r["dtheta_deg"]), masses.index(r["mass_kg"])] = r["efficiency"]
        grids[v] = g
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (title, g, cmap) in zip(axes, (("ORV efficiency", grids["orv"], "viridis"),
                                           ("MVS efficiency", grids["mvs"], "viridis"),
                                           ("ORV - MVS", grids["orv"] - grids["mvs"], "coolwarm"))):
        lim = np.nanmax(np.abs(g)) if cmap == "coolwarm" and np.isfinite(g).any() else None
        im = ax.imshow(g, origin="lower", aspect="auto", cmap=cmap,
                       vmin=-lim if lim else None, vmax=lim if lim else None)
        ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses], fontsize=7)
        ax.set_yticks(range(len(rises)), [f"{d:g}" for d in rises], fontsize=7)
        ax.set_xlabel("tip mass (kg)")
        ax.set_ylabel("rise (deg)")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    save_figure(fig, path)
    return True


def plot_qn_sweep(trajectories: Sequence[dict], path: str | Path) -> None:
    plt = _plt()
    valves = [v for v in VALVES if any(t["valve"] == v for t in trajectories)]
    fig, axes = plt.subplots(2, len(valves), figsize=(6 * len(valves), 7), squeeze=False, sharex=True)
    for j, v in enumerate(valves):
        sel = sorted((t for t in trajectories if t["valve"] == v), key=lambda t: t["qn_lpm"])
        for i, t in enumerate(sel):
            if i == 0:
                axes[0, j].plot(t["time"], np.degrees(t["reference"]), "k--", lw=1.2, label="reference")
            axes[0, j].plot(t["time"], np.degrees(t["angle"]), color=f"C{i}", lw=1.1, label=f"Q_N {t['qn_lpm']:g} l/min")
            if t["muscle_pressures"].shape[1] > 1:
                axes[1, j].plot(t["time"], t["muscle_pressures"][:, 1] / 1e3, color=f"C{i}", lw=1.1)
        axes[0, j].set_title(f"{v.upper()}: reference case, Q_N sweep (k_th = 1)", fontsize=9)
        axes[0, j].set_ylabel("angle (deg)")
        axes[0, j].legend(fontsize=7, loc="lower right")
        axes[1, j].set_ylabel("muscle 2 pressure (kPa)")
        axes[1, j].set_xlabel("time (s)")
    fig.tight_layout()
    save_figure(fig, path)


def _rel_path(path: Path, start: Path) -> str:
    try:
        return os.path.relpath(path, start)
    except ValueError:
        return str(path)


def study_report(rows: Sequence[dict], bench: dict[str, Any] | None, figures: dict[str, Path], docs: Path,
                 conditions: Sequence[Condition], valves: Sequence[str], command: str, wall_s: float) -> str:
    """docs/reproduction.md: the study's parametric studies with the baseline, and how our numbers compare."""
    grid = [r for r in rows if r["experiment"] == "grid"]
    qn = [r for r in rows if r["experiment"] == "qn_sweep"]
    base1 = _pick(grid, kth=1.0)
    refs = {v: next((r for r in base1 if r["valve"] == v and _is_ref(r)), None) for v in valves}
    kths = sorted({r["kth"] for r in grid}, reverse=True)
    fig = {k: _rel_path(p, docs) for k, p in figures.items()}
    n_cond = len(conditions)
    rises = sorted({c.dtheta_deg for c in conditions})
    masses = sorted({c.mass_kg for c in conditions})
    out = [
        "# Reproduction of the study's parametric studies",
        "",
        "Generated by `" + command + "` (the baseline controller through the same environment roll-out and "
        f"metric code as any policy; {wall_s:.1f} s wall). Raw rows: `results.csv` in the evaluation's --out "
        "folder. Numbers are ours; the study's findings quoted are the ones the specification states "
        "(recruitment at about -13 deg with a dip of about 2 deg in the reference case, priming helps the MVS "
        "but not the ORV, the dwell shortens with Q_N and tracking fails at 4 l/min, the bench's sequential "
        "pressurization with its dips); we quote no other study numbers.",
        "",
        f"Grid: {n_cond} condition(s), rise in {{{', '.join(f'{d:g}' for d in rises)}}} deg x tip mass in "
        f"{{{', '.join(f'{m:g}' for m in masses)}}} kg, T = 0.5 s, ending at 0 deg; plant preset `default` "
        "(docs/model.md), 2 muscles. IAE in rad s over [0, T]; efficiency = bundle work / E_in; dip = largest "
        "reference - angle in the 0.15 s after recruitment; dwell = time from recruitment until muscle 2 "
        "exceeds 1 kPa (de-slacked).",
        "",
        "## 1. Reference case (20 deg, 2.2 kg, k_th = 1)",
        "",
    ]
    ref_rows = [(v.upper(), _fmt(r["recruit_angle_deg"], ".2f"), _fmt(r["dip_deg"], ".2f"),
                 _fmt(r["max_abs_error_deg"], ".2f"), _fmt(r["dwell_s"], ".3f"), _fmt(r["iae"]),
                 _fmt(r["efficiency"], ".4f"), r["status"]) for v, r in refs.items() if r is not None]
    if ref_rows:
        out += [markdown_table(("valve", "recruitment (deg)", "dip (deg)", "max abs error (deg)", "dwell (s)",
                                "IAE (rad s)", "efficiency", "status"), ref_rows), ""]
    else:
        out += ["The reference case is not on this grid.", ""]
    if "trajectories" in fig:
        out += [f"![reference-case trajectories]({fig['trajectories']})", ""]
    out += [
        "## 2. Priming threshold k_th",
        "",
        "Baseline for each k_th in the study's sweep, averaged over the grid (IAE / k_th=1: the ratio of "
        "the grid means) and on the reference case.",
        "",
        kth_table(grid),
        "",
    ]
    if "kth" in fig:
        out += [f"![IAE and efficiency against k_th]({fig['kth']})", ""]
    out += ["## 3. Efficiency, ORV against MVS (k_th = 1)", ""]
    index = {(r["valve"], r["dtheta_deg"], r["mass_kg"]): r for r in base1}
    eff_rows, diffs = [], []
    for c in conditions:
        o, m = index.get(("orv", c.dtheta_deg, c.mass_kg)), index.get(("mvs", c.dtheta_deg, c.mass_kg))
        if o is None or m is None:
            continue
        d = None if o["efficiency"] is None or m["efficiency"] is None else o["efficiency"] - m["efficiency"]
        if d is not None:
            diffs.append(d)
        eff_rows.append((f"{c.dtheta_deg:g}", f"{c.mass_kg:g}", _fmt(o["iae"]), _fmt(m["iae"]),
                         _fmt(o["efficiency"], ".4f"), _fmt(m["efficiency"], ".4f"), _fmt(d, "+.4f")))
    mean_o = _mean(r["efficiency"] for r in base1 if r["valve"] == "orv")
    mean_m = _mean(r["efficiency"] for r in base1 if r["valve"] == "mvs")
    if eff_rows:
        eff_rows.append(("**mean**", "", _fmt(_mean(r["iae"] for r in base1 if r["valve"] == "orv")),
                         _fmt(_mean(r["iae"] for r in base1 if r["valve"] == "mvs")), _fmt(mean_o, ".4f"),
                         _fmt(mean_m, ".4f"), _fmt(_mean(diffs), "+.4f")))
        out += [markdown_table(("rise (deg)", "mass (kg)", "ORV IAE", "MVS IAE", "ORV efficiency",
                                "MVS efficiency", "ORV - MVS"), eff_rows), ""]
    else:
        out += ["(needs both valves)", ""]
    for key, alt in (("efficiency", "efficiency maps"), ("heatmaps", "IAE over the grid"),
                     ("eff_vs_iae", "efficiency against IAE")):
        if key in fig:
            out += [f"![{alt}]({fig[key]})", ""]
    out += ["## 4. Nominal flow Q_N (reference case, k_th = 1)", ""]
    qn_rows = [(f"{r['qn_lpm']:g}", r["valve"].upper(), _fmt(r["iae"]), _fmt(r["max_abs_error_deg"], ".2f"),
                _fmt(r["recruit_angle_deg"], ".2f"), _fmt(r["dip_deg"], ".2f"), _fmt(r["dwell_s"], ".3f"),
                _fmt(r["efficiency"], ".4f"), r["status"])
               for r in sorted(qn, key=lambda r: (r["valve"], r["qn_lpm"]))]
    if qn_rows:
        out += [markdown_table(("Q_N (l/min)", "valve", "IAE (rad s)", "max abs error (deg)", "recruitment (deg)",
                                "dip (deg)", "dwell (s)", "efficiency", "status"), qn_rows), ""]
    if "qn" in fig:
        out += [f"![Q_N sweep]({fig['qn']})", ""]
    out += ["## 5. Bench validation experiment (preset `bench`)", ""]
    if bench is not None:
        first = bench.get("first_pressurized_s") or []
        final = bench.get("final_pressures_kpa") or []
        out += [markdown_table(("quantity", "value"), [
            ("source pressure at the start (kPa)", _fmt(bench["supply_start_kpa"], ".1f")),
            ("source minimum while muscle 1 fills (kPa)", _fmt(bench["supply_min_while_m1_fills_kpa"], ".1f")),
            *[(f"muscle {i + 1} at half its final pressure (s)", _fmt(t, ".3f")) for i, t in enumerate(first)],
            ("port 2 starts to open (spool at 2w) (s)", _fmt(bench["port2_opens_s"], ".3f")),
            ("muscle 1 dip after port 2 opens (kPa)", _fmt(bench["muscle1_dip_after_port2_kpa"], ".2f")),
            ("source dip after port 2 opens (kPa)", _fmt(bench["supply_dip_after_port2_kpa"], ".2f")),
            *[(f"muscle {i + 1} final pressure (kPa)", _fmt(p, ".1f")) for i, p in enumerate(final)],
            ("status", bench["status"]),
        ]), ""]
        if "bench" in fig:
            out += [f"![bench pressures]({fig['bench']})", ""]
    else:
        out += ["(the bench runs with the ORV only; not requested)", ""]
    out += ["## 6. Discussion: where our numbers agree with the study and where they do not", ""]
    out += _discussion(grid, qn, refs, kths, bench, mean_o, mean_m, diffs)
    return "\n".join(out) + "\n"


def _discussion(grid, qn, refs, kths, bench, mean_o, mean_m, diffs) -> list[str]:
    text = []
    o, m = refs.get("orv"), refs.get("mvs")
    if o is not None and m is not None:
        text.append(
            f"* **Recruitment angle.** Muscle 2 is recruited at {_fmt(o['recruit_angle_deg'], '.2f')} deg (ORV) and "
            f"{_fmt(m['recruit_angle_deg'], '.2f')} deg (MVS); the study reports about -13 deg. This agreement is "
            "by construction: the bundle's rest offset x_b0 = 14 mm was calibrated for it (docs/model.md §11), "
            "so it is not an independent confirmation."
        )
        text.append(
            f"* **Dip at recruitment.** The MVS dips {_fmt(m['dip_deg'], '.2f')} deg, as the study's about 2 deg "
            f"(again a calibrated quantity: dp_N = 3.5 MPa was chosen for it). The ORV dips only "
            f"{_fmt(o['dip_deg'], '.2f')} deg: the gap the calibration states (0.77 vs about 2 deg). In our ORV, "
            "the shared spool chamber lets muscle 1's fluid cross-flow into the slack muscle 2 when port 2 opens, "
            "and with the `min` cross-flow rule no variant that keeps cross-flow reaches 2 deg (`max` gives "
            "0.26 deg with a 6.4 deg overshoot; only `none`, the MVS in ORV clothing, gives 2 deg). We keep the gap "
            "rather than tune it away."
        )
        text.append(
            f"* **After recruitment.** Both architectures overshoot once muscle 2 turns taut: max abs error "
            f"{_fmt(o['max_abs_error_deg'], '.2f')} deg (ORV) and {_fmt(m['max_abs_error_deg'], '.2f')} deg (MVS), "
            "in the second half of the rise (the calibration's ~3 deg post-recruitment overshoot). The PI alone "
            "absorbs the step in force when the second muscle takes load; the study says tracking is accurate "
            "until recruitment and reports nothing after it, so this is a difference we cannot check against it."
        )
    # k_th
    def ratio(valve, k):
        sel = _mean(r["iae"] for r in grid if r["valve"] == valve and r["kth"] == k)
        one = _mean(r["iae"] for r in grid if r["valve"] == valve and r["kth"] == 1.0)
        return None if sel is None or not one else sel / one

    lower = [k for k in kths if k < 1.0]
    if lower:
        r_m = {k: ratio("mvs", k) for k in lower}
        r_o = {k: ratio("orv", k) for k in lower}
        mvs_helps = all(v is not None and v < 1.0 for v in r_m.values())
        orv_no = all(v is not None and v >= 0.99 for v in r_o.values())
        ref_dip = {v: {r["kth"]: r["dip_deg"] for r in grid if r["valve"] == v and _is_ref(r)} for v in VALVES}
        k95 = 0.95 if 0.95 in lower else lower[0]
        sentence = (
            f"* **Priming (k_th < 1).** Over the grid the MVS's mean IAE falls to "
            f"{_fmt(r_m[k95], '.2f')}x its k_th = 1 value at k_th = {k95:g} and to {_fmt(r_m[lower[-1]], '.2f')}x at "
            f"{lower[-1]:g}; on the reference case its dip goes from {_fmt(ref_dip['mvs'].get(1.0), '.2f')} to "
            f"{_fmt(ref_dip['mvs'].get(k95), '.2f')} deg at k_th = {k95:g}. The ORV gains nothing: "
            f"{_fmt(r_o[k95], '.3f')}x at {k95:g}, then worse, {_fmt(r_o[lower[-1]], '.1f')}x at {lower[-1]:g} "
            f"(reference-case dip {_fmt(ref_dip['orv'].get(k95), '.2f')} deg at {k95:g}, "
            f"{_fmt(ref_dip['orv'].get(lower[-1]), '.2f')} deg at {lower[-1]:g}): to prime muscle k+1 the ORV's "
            "spool must pass port k, which it then opens fully, so muscle k can no longer be metered."
        )
        if mvs_helps and orv_no:
            sentence += " This is the study's finding, qualitatively."
        else:
            sentence += " This departs from the study's finding (priming helps the MVS, not the ORV) where noted."
        eff_m = {k: _mean(r["efficiency"] for r in grid if r["valve"] == "mvs" and r["kth"] == k) for k in kths}
        sentence += (
            f" Priming costs the MVS efficiency (mean {_fmt(eff_m.get(1.0), '.3f')} at k_th = 1, "
            f"{_fmt(eff_m.get(lower[-1]), '.3f')} at {lower[-1]:g}): muscle 2 is filled before it is needed. "
            "How much fluid priming delivers is our design (docs/model.md §7: 10 % of stroke until 10 kPa, then a "
            "5 kPa hold); the study does not give it, so the size of these effects is ours."
        )
        text.append(sentence)
    # Q_N
    if qn:
        lines = []
        for v in VALVES:
            sel = sorted((r for r in qn if r["valve"] == v), key=lambda r: r["qn_lpm"])
            if not sel:
                continue
            dw = ", ".join(f"{_fmt(r['dwell_s'], '.3f')} s" for r in sel)
            ia = ", ".join(_fmt(r["iae"], ".2g") for r in sel)
            lines.append(f"{v.upper()} dwell {dw}; IAE {ia}")
        qs = sorted({r["qn_lpm"] for r in qn})
        low = [r for r in qn if r["qn_lpm"] == qs[0]]
        top = [r for r in qn if r["qn_lpm"] == qs[-1]]
        low_err = max(r["max_abs_error_deg"] for r in low)
        top_err = max(r["max_abs_error_deg"] for r in top)
        dwell_falls, trend = {}, {}
        for v in VALVES:
            sel = sorted((r for r in qn if r["valve"] == v), key=lambda r: r["qn_lpm"])
            d = [r["dwell_s"] for r in sel]
            if d and all(x is not None for x in d):
                dwell_falls[v] = all(b <= a + 1e-9 for a, b in zip(d, d[1:]))
                grows = all(b >= a - 1e-9 for a, b in zip(d, d[1:]))
                shortest = sel[int(np.argmin(d))]["qn_lpm"]
                trend[v] = ("shortens with Q_N" if dwell_falls[v] else "grows with Q_N" if grows else
                            "is not monotone in Q_N") + f", shortest at {shortest:g} l/min"
        text.append(
            f"* **Nominal flow Q_N** ({', '.join(f'{q:g}' for q in qs)} l/min): " + "; ".join(lines) + ". "
            f"At {qs[0]:g} l/min tracking fails as in the study: the valve cannot pass the flow the rise needs, the "
            f"arm falls behind before recruitment (max abs error {low_err:.1f} deg against {top_err:.1f} deg at "
            f"{qs[-1]:g} l/min) and recruits early in angle. "
            + ("Our dwell does shorten monotonically with Q_N, as in the study."
               if dwell_falls and all(dwell_falls.values()) else
               "Our dwell does **not** shorten with Q_N as the study's does ("
               + "; ".join(f"{v.upper()}: it {t}" for v, t in trend.items())
               + "). Our reading: the baseline's feedforward inverts the "
               "orifice law with the same Q_N as the plant, so at a larger Q_N it opens the port proportionally "
               "less and the flow into the slack muscle is set by the controller (feedforward plus its PI state "
               "at recruitment) rather than by the valve's capacity; at low Q_N the arm already lags at "
               "recruitment and the wound-up PI opens port 2 wider, so muscle 2 de-slacks sooner. The study's "
               "controller details and its dwell measure are not in our specification; we report ours as is.")
        )
    if mean_o is not None and mean_m is not None:
        wins = sum(d > 1e-6 for d in diffs)
        ties = sum(abs(d) <= 1e-6 for d in diffs)
        text.append(
            f"* **Efficiency.** Mean over the grid at k_th = 1: ORV {mean_o:.4f}, MVS {mean_m:.4f} "
            f"(ORV higher in {wins}, equal to 1e-6 in {ties}, lower in {len(diffs) - wins - ties} of {len(diffs)} "
            "conditions). Where one muscle suffices (light loads) the two are the same machine and tie; "
            "where muscle 2 is recruited they differ by the ORV's cross-flow and its port-k-fully-open state. "
            "The study compares the two architectures' efficiency on this grid; its values are not in our "
            "specification, so we state ours without a numeric comparison. Our E_in is the spec's "
            "`integral P_s sum V_i' dt` (geometric volume), not the supply's hydraulic energy (`energy_supply_j`)."
        )
    if bench is not None:
        seq = "in sequence" if bench.get("sequential") else "NOT in sequence"
        first = bench.get("first_pressurized_s") or [None, None]
        text.append(
            f"* **Bench.** The muscles pressurize {seq} (half pressure at {_fmt(first[0], '.2f')} s and "
            f"{_fmt(first[1], '.2f')} s); the source droops to {_fmt(bench['supply_min_while_m1_fills_kpa'], '.1f')} "
            f"kPa from {_fmt(bench['supply_start_kpa'], '.0f')} kPa while muscle 1 fills, and when port 2 opens "
            f"muscle 1 dips by {_fmt(bench['muscle1_dip_after_port2_kpa'], '.1f')} kPa (the source by "
            f"{_fmt(bench['supply_dip_after_port2_kpa'], '.1f')} kPa): the three features the study describes, "
            "qualitatively. The sizes depend on values the study does not give (the regulator, the load damping "
            "of 100 N s/m that we chose, docs/model.md §6)."
        )
    text.append(
        "* **Why numbers differ in general.** The calibrated choices of docs/model.md §11 (dp_N = 3.5 MPa per land "
        "instead of the printed 350 kPa, the `min` cross-flow rule, the tip mass as a gravity load only) were made "
        "to match the reference-case recruitment angle and MVS dip; everything else (the grid, the k_th and Q_N "
        "sweeps, the bench) follows from them without further tuning. The controller runs at 1 kHz on sampled "
        "sensors, and its priming and anti-windup are our designs."
    )
    return text


def write_study(rows: Sequence[dict], trajectories: Sequence[dict], bench: dict[str, Any] | None, docs: Path,
                conditions: Sequence[Condition], valves: Sequence[str], command: str, wall_s: float) -> list[Path]:
    """Figures under docs/figures/ and docs/reproduction.md (all atomic); returns the paths written."""
    figdir = docs / "figures"
    grid = [r for r in rows if r["experiment"] == "grid"]
    base1 = _pick(grid, kth=1.0)
    figures: dict[str, Path] = {}
    ref_traj = [t for t in trajectories if t["experiment"] == "grid" and t["kth"] in (1.0, 0.95)]
    ref_traj.sort(key=lambda t: (-t["kth"], VALVES.index(t["valve"])))
    if ref_traj:
        c = ref_traj[0]["condition"]
        figures["trajectories"] = figdir / "repro_reference_trajectories.png"
        plot_trajectories(ref_traj, figures["trajectories"],
                          f"{'reference case' if c.is_reference else 'condition'} {c.label()}: baseline, "
                          "k_th = 1 and 0.95")
    if plot_vs_kth(grid, figdir / "repro_kth_sweep.png"):
        figures["kth"] = figdir / "repro_kth_sweep.png"
    if {"orv", "mvs"} <= set(valves) and plot_efficiency_maps(base1, figdir / "repro_efficiency_maps.png"):
        figures["efficiency"] = figdir / "repro_efficiency_maps.png"
    if plot_iae_heatmaps(base1, figdir / "repro_iae_heatmaps.png"):
        figures["heatmaps"] = figdir / "repro_iae_heatmaps.png"
    plot_efficiency_vs_iae(grid, figdir / "repro_efficiency_vs_iae.png")
    figures["eff_vs_iae"] = figdir / "repro_efficiency_vs_iae.png"
    qn_traj = [t for t in trajectories if t["experiment"] == "qn_sweep"]
    if qn_traj:
        figures["qn"] = figdir / "repro_qn_sweep.png"
        plot_qn_sweep(qn_traj, figures["qn"])
    if bench is not None and bench.get("result") is not None:
        from .plotting import plot_bench  # atomic as well

        figures["bench"] = figdir / "repro_bench.png"
        plot_bench(bench["result"], figures["bench"])
    text = study_report(rows, bench, figures, docs, conditions, valves, command, wall_s)
    atomic_write_text(docs / "reproduction.md", text)
    return [*figures.values(), docs / "reproduction.md"]
