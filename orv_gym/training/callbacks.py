"""Callbacks of a training run: SB3's checkpoint and evaluation callbacks, with atomic writes on top.

SB3's own savers write in place (a crash mid-write leaves a broken file under
the final name), so every file goes through :func:`orv_gym.atomic_files.atomic_save`.
The schedule, the file names and the evaluation (which syncs the
VecNormalize statistics into the evaluation env itself) are SB3's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from ..atomic_files import atomic_save, atomic_write_text
from .config import RunConfig

LATEST_FILE = "latest.json"  # in checkpoints/: the newest complete checkpoint, written last
TRACKING_FILE = "tracking.json"  # in eval/: IAE and efficiency of every periodic evaluation (learning curves)
#: an off-policy run's replay buffer: one file, overwritten at every checkpoint
REPLAY_BUFFER_FILE = "replay_buffer.pkl"  # one file, overwritten: a buffer per checkpoint would fill the disk


def save_model(model, path: Path) -> None:
    """``model.save`` atomically (the temporary name ends with ``.zip``, so SB3 adds no suffix)."""
    atomic_save(path, model.save)


class AtomicCheckpointCallback(CheckpointCallback):
    """SB3's CheckpointCallback, every file written atomically, then ``latest.json`` naming them.

    ``save_freq_steps`` counts env steps over all ``n_envs`` envs (0: only the
    final checkpoint, :meth:`save`). The replay buffer (off-policy
    algorithms) is one overwritten file, :data:`REPLAY_BUFFER_FILE`.
    """

    def __init__(self, folder: Path, save_freq_steps: int, n_envs: int, off_policy: bool) -> None:
        super().__init__(save_freq=max(save_freq_steps // n_envs, 1) if save_freq_steps > 0 else 0,
                         save_path=str(folder), name_prefix="model", save_replay_buffer=off_policy,
                         save_vecnormalize=True)
        self.folder = Path(folder)

    def _on_step(self) -> bool:
        if self.save_freq > 0 and self.n_calls % self.save_freq == 0:
            self.save()
        return True

    def save(self) -> None:
        model_path = Path(self._checkpoint_path(extension="zip"))
        entry = {"timesteps": self.num_timesteps, "model": model_path.name}
        save_model(self.model, model_path)
        venv = self.model.get_vec_normalize_env()
        if venv is not None:
            path = Path(self._checkpoint_path("vecnormalize_", extension="pkl"))
            entry["vecnormalize"] = path.name
            atomic_save(path, venv.save)
        model = self.model
        if self.save_replay_buffer and isinstance(model, OffPolicyAlgorithm) and model.replay_buffer is not None:
            entry["replay_buffer"] = REPLAY_BUFFER_FILE
            atomic_save(self.folder / REPLAY_BUFFER_FILE, model.save_replay_buffer)
        atomic_write_text(self.folder / LATEST_FILE, json.dumps(entry, indent=2))


class SaveBestModel(BaseCallback):
    """Run by EvalCallback on a new best: ``best_model.zip`` and ``best_vecnormalize.pkl``, atomically.

    (EvalCallback's own ``best_model_save_path`` writes in place and not the statistics.)
    """

    def __init__(self, folder: Path) -> None:
        super().__init__()
        self.folder = Path(folder)

    def _on_step(self) -> bool:
        save_model(self.model, self.folder / "best_model.zip")
        venv = self.model.get_vec_normalize_env()
        if venv is not None:
            atomic_save(self.folder / "best_vecnormalize.pkl", venv.save)
        return True


class TrackingEvalCallback(EvalCallback):
    """SB3's EvalCallback, also logging the tracking metrics of every evaluation.

    The return mixes IAE and energy; the learning curves of the results are in
    the study's metrics, so each evaluation's per-episode IAE (rad s) and
    efficiency (work / E_in) go to TensorBoard (``eval/mean_iae``,
    ``eval/mean_efficiency``) and to ``eval/tracking.json`` (rewritten
    atomically after each evaluation: ``timesteps`` and, per evaluation, the
    per-episode lists ``iae`` and ``efficiency``).
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._episode = {"iae": 0.0, "work": 0.0, "energy_in": 0.0}
        self._finished: list[dict[str, float]] = []
        self.tracking: dict[str, list] = {"timesteps": [], "iae": [], "efficiency": []}

    def _init_callback(self) -> None:
        super()._init_callback()
        # a resumed run continues its curve (a new run's folder has no file)
        path = Path(self.log_path).parent / TRACKING_FILE if self.log_path is not None else None
        if path is not None and path.is_file():
            old = json.loads(path.read_text())
            keep = [i for i, t in enumerate(old.get("timesteps", [])) if t <= self.model.num_timesteps]
            self.tracking = {k: [old[k][i] for i in keep] for k in ("timesteps", "iae", "efficiency")}

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        info = locals_["info"]
        self._episode["iae"] += float(info["step_iae_rad_s"])
        self._episode["work"] += float(info["work_j"])
        self._episode["energy_in"] += float(info["energy_in_j"])
        if locals_["done"]:
            self._finished.append(self._episode)
            self._episode = {"iae": 0.0, "work": 0.0, "energy_in": 0.0}

    def _on_step(self) -> bool:
        self._finished = []
        evaluations = len(self.evaluations_timesteps)
        keep_going = super()._on_step()
        if self._finished and (self.log_path is None or len(self.evaluations_timesteps) > evaluations):
            iae = [e["iae"] for e in self._finished]
            eff = [e["work"] / e["energy_in"] if e["energy_in"] > 0 else float("nan") for e in self._finished]
            self.tracking["timesteps"].append(int(self.num_timesteps))
            self.tracking["iae"].append(iae)
            self.tracking["efficiency"].append(eff)
            self.logger.record("eval/mean_iae", float(np.mean(iae)))
            self.logger.record("eval/mean_efficiency", float(np.nanmean(eff)) if np.isfinite(eff).any() else 0.0)
            if self.log_path is not None:
                atomic_write_text(Path(self.log_path).parent / TRACKING_FILE, json.dumps(self.tracking))
        return keep_going


def make_callbacks(model_dir: Path, config: RunConfig, eval_env, off_policy: bool):
    """(all callbacks, the checkpoint callback) of a run writing into ``model_dir``."""
    callbacks: list[BaseCallback] = []
    if config.eval_freq > 0:
        callbacks.append(
            TrackingEvalCallback(
                eval_env,
                n_eval_episodes=len(config.eval_conditions),
                eval_freq=max(config.eval_freq // config.n_envs, 1),
                log_path=str(model_dir / "eval"),
                best_model_save_path=None,
                callback_on_new_best=SaveBestModel(model_dir),
                deterministic=True,
                verbose=0,
            )
        )
    checkpoint = AtomicCheckpointCallback(model_dir / "checkpoints", config.save_freq, config.n_envs, off_policy)
    callbacks.append(checkpoint)
    return CallbackList(callbacks), checkpoint


def read_tracking(run_folder: str | Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(timesteps, mean IAE per evaluation) of a run's ``eval/tracking.json``; None if it has none."""
    path = Path(run_folder) / "eval" / TRACKING_FILE
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    return np.asarray(data["timesteps"], dtype=float), np.array([np.mean(v) for v in data["iae"]], dtype=float)
