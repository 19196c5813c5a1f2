"""Training machinery behind ``train.py``: algorithms, hyperparameters, callbacks, run folders.

A run folder holds everything needed to reproduce or resume a run::

    config.json          resolved configuration + library versions (written first)
    model.zip            the final model (atomic write)
    best_model.zip       the best model by the periodic evaluation (atomic write)
    vecnormalize.pkl     VecNormalize statistics, when used (atomic write)
    checkpoints/         periodic checkpoints + latest.json (atomic writes)
    tb/                  TensorBoard logs
    eval/                evaluations.npz from the evaluation callback
"""

from __future__ import annotations

import inspect
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

HYPERPARAMS_FILE = Path(__file__).resolve().parent.parent / "agents" / "hyperparams.yml"
ENV_IDS = ("orv_gym/ORVArm-v0", "orv_gym/MVSArm-v0")


class TrainingError(ValueError):
    """A training configuration that cannot run, with the offending value named."""


# ---------------------------------------------------------------------------
# algorithms


def algorithms() -> dict[str, type]:
    """Algorithm name -> SB3 class (sb3-contrib's too, when installed)."""
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    algos: dict[str, type] = {"a2c": A2C, "ddpg": DDPG, "ppo": PPO, "sac": SAC, "td3": TD3}
    try:
        from sb3_contrib import ARS, TQC, TRPO, CrossQ

        algos.update({"ars": ARS, "tqc": TQC, "trpo": TRPO, "crossq": CrossQ})
    except ImportError:  # sb3-contrib is optional
        pass
    return algos


def algorithm(name: str) -> type:
    algos = algorithms()
    try:
        return algos[name.lower()]
    except KeyError:
        raise TrainingError(f"unknown algorithm {name!r}; choose one of {sorted(algos)}") from None


def is_off_policy(cls: type) -> bool:
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    return issubclass(cls, OffPolicyAlgorithm)


# ---------------------------------------------------------------------------
# configuration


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
    """Hyperparameters for (env id, algo) from a YAML file shaped ``{env_id or "default": {algo: {...}}}``."""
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


@dataclass
class RunConfig:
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
        return {k: v for k, v in self.__dict__.items()}


def check_algo_kwargs(cls: type, kwargs: dict[str, Any]) -> None:
    """Refuse a hyperparameter the algorithm's constructor does not take."""
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise TrainingError(
            f"{cls.__name__} does not take hyperparameter(s) {unknown}; it takes {sorted(accepted)}"
        )


def library_versions() -> dict[str, str]:
    import gymnasium
    import numba
    import stable_baselines3
    import torch

    import orv_gym

    versions = {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "numba": numba.__version__,
        "orv_gym": orv_gym.__version__,
    }
    try:
        import sb3_contrib

        versions["sb3_contrib"] = sb3_contrib.__version__
    except ImportError:
        pass
    return versions


# ---------------------------------------------------------------------------
# atomic files


def _public_mode(path: str) -> None:
    """mkstemp creates 0600 files; give the final file the usual permissions (0666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    _public_mode(tmp)
    os.replace(tmp, path)


def atomic_save(saver, path: Path) -> None:
    """Run ``saver(tmp_path)`` then move the result onto ``path``: never a half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        saver(tmp)
        _public_mode(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def save_model(model, path: Path) -> None:
    # SB3 appends ".zip" unless the name already ends with it; the temp name does
    atomic_save(model.save, path)


# ---------------------------------------------------------------------------
# environments


class FixedConditions(gym.Wrapper):
    """Cycles through a fixed list of task conditions on every reset (for evaluation)."""

    def __init__(self, env: gym.Env, conditions: list[dict[str, float]]) -> None:
        super().__init__(env)
        if not conditions:
            raise TrainingError("evaluation needs at least one condition")
        self.conditions = list(conditions)
        self._next = 0

    def reset(self, *, seed=None, options=None):
        options = {**self.conditions[self._next % len(self.conditions)], **(options or {})}
        self._next += 1
        return self.env.reset(seed=seed, options=options)


def make_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict, vec_env: str, conditions=None):
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import orv_gym  # noqa: F401  (registers the ids)

    if env_id not in gym.registry:
        raise TrainingError(f"unknown env id {env_id!r}; orv_gym registers {list(ENV_IDS)}")
    classes = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv, "batched": None}
    if vec_env not in classes:
        raise TrainingError(f"--vec-env must be one of {sorted(classes)}, got {vec_env!r}")
    wrapper = (lambda env: FixedConditions(env, conditions)) if conditions else None
    try:
        gym.make(env_id, **env_kwargs).close()  # fail here, with the env's own message, not in a subprocess
    except (TypeError, ValueError) as exc:
        raise TrainingError(f"cannot make {env_id} with env kwargs {env_kwargs}: {exc}") from None
    if vec_env == "batched" and not conditions:
        from stable_baselines3.common.vec_env import VecMonitor

        from .envs.sb3 import BatchedVecEnv

        venv = BatchedVecEnv(env_id, n_envs, env_kwargs)
        venv.seed(seed)
        return VecMonitor(venv)
    return sb3_make_vec_env(
        env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, vec_env_cls=classes[vec_env],
        wrapper_class=wrapper,
    )


# ---------------------------------------------------------------------------
# callbacks


def make_callbacks(model_dir: Path, config: RunConfig, eval_env, off_policy: bool):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback

    class SaveBestAtomically(BaseCallback):
        def _on_step(self) -> bool:
            save_model(self.model, model_dir / "best_model.zip")
            env = self.model.get_vec_normalize_env()
            if env is not None:
                atomic_save(env.save, model_dir / "best_vecnormalize.pkl")
            return True

    class AtomicCheckpoint(BaseCallback):
        """Every ``save_freq`` steps: model, VecNormalize stats, replay buffer, then latest.json."""

        def __init__(self, save_freq: int) -> None:
            super().__init__()
            self.save_freq = save_freq

        def _on_step(self) -> bool:
            if self.save_freq > 0 and self.n_calls % max(self.save_freq // config.n_envs, 1) == 0:
                self.save()
            return True

        def save(self) -> None:
            steps = self.num_timesteps
            folder = model_dir / "checkpoints"
            entry = {"timesteps": steps, "model": f"model_{steps}.zip"}
            save_model(self.model, folder / entry["model"])
            env = self.model.get_vec_normalize_env()
            if env is not None:
                entry["vecnormalize"] = f"vecnormalize_{steps}.pkl"
                atomic_save(env.save, folder / entry["vecnormalize"])
            if off_policy:
                entry["replay_buffer"] = "replay_buffer.pkl"
                atomic_save(self.model.save_replay_buffer, folder / "replay_buffer.pkl")
            atomic_write_text(folder / "latest.json", json.dumps(entry, indent=2))

    callbacks = []
    if config.eval_freq > 0:
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=len(config.eval_conditions),
                eval_freq=max(config.eval_freq // config.n_envs, 1),
                log_path=str(model_dir / "eval"),
                best_model_save_path=None,
                callback_on_new_best=SaveBestAtomically(),
                deterministic=True,
                verbose=0,
            )
        )
    checkpoint = AtomicCheckpoint(config.save_freq)
    callbacks.append(checkpoint)
    return CallbackList(callbacks), checkpoint


def default_eval_conditions() -> list[dict[str, float]]:
    """The corners and the middle of the study's grid, plus the reference case."""
    return [
        {"dtheta_deg": 20.0, "mass_kg": 2.2},
        {"dtheta_deg": 20.0, "mass_kg": 1.0},
        {"dtheta_deg": 45.0, "mass_kg": 2.2},
        {"dtheta_deg": 45.0, "mass_kg": 1.0},
        {"dtheta_deg": 30.0, "mass_kg": 1.8},
        {"dtheta_deg": 35.0, "mass_kg": 1.4},
    ]


def wall_clock() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


# ---------------------------------------------------------------------------
# train / resume (the logic behind train.py; `args` is train.py's argparse namespace)


def train(args) -> int:
    # 1. resolve the configuration (every error before anything is written)
    cls = algorithm(args.algo)
    hp = load_hyperparams(args.hyperparams, args.env, args.algo.lower())
    env_kwargs = {**hp.pop("env_kwargs", {}), **parse_env_kwargs(args.env_kwargs)}
    timesteps = int(args.timesteps if args.timesteps is not None else hp.pop("n_timesteps", 100000))
    hp.pop("n_timesteps", None)
    n_envs = int(args.n_envs if args.n_envs is not None else hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    normalize = hp.pop("normalize", None)
    normalize = {"norm_obs": True, "norm_reward": False} if normalize is True else (normalize or None)
    policy = hp.pop("policy", "MlpPolicy")
    check_algo_kwargs(cls, hp)
    if timesteps <= 0 or n_envs <= 0:
        raise TrainingError(f"--timesteps and --n-envs must be > 0, got {timesteps} and {n_envs}")
    out = Path(args.out or f"runs/{args.env.split('/')[-1]}_{args.algo.lower()}_{args.seed}")
    if (out / "config.json").exists():
        raise TrainingError(f"{out} already holds a run; use --resume {out} or another --out")
    config = RunConfig(
        env_id=args.env, algo=args.algo.lower(), timesteps=timesteps, seed=args.seed, n_envs=n_envs,
        vec_env=args.vec_env, env_kwargs=env_kwargs, algo_kwargs=hp, policy=policy, normalize=normalize,
        eval_freq=args.eval_freq, eval_conditions=default_eval_conditions(), save_freq=args.save_freq,
        device=args.device, out=str(out), hyperparams_file=str(args.hyperparams or HYPERPARAMS_FILE),
        versions=library_versions(), started=wall_clock(),
    )
    env, eval_env = build_envs(config)

    # 2. the model
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(config.seed)
    model = cls(
        policy, env, seed=config.seed, device=config.device, tensorboard_log=str(out / "tb"), verbose=0,
        **T_kwargs(config.algo_kwargs),
    )
    atomic_write_text(out / "config.json", json.dumps(config.to_json(), indent=2))
    return learn(model, config, eval_env, out, timesteps, reset=True, progress=not args.no_progress)


def T_kwargs(kwargs: dict) -> dict:
    """YAML gives policy_kwargs.activation_fn as a name; SB3 wants the torch class."""
    kwargs = dict(kwargs)
    pk = dict(kwargs.get("policy_kwargs") or {})
    if isinstance(pk.get("activation_fn"), str):
        import torch.nn as nn

        pk["activation_fn"] = getattr(nn, pk["activation_fn"])
    if pk:
        kwargs["policy_kwargs"] = pk
    return kwargs


def build_envs(config: RunConfig):
    from stable_baselines3.common.vec_env import VecNormalize

    env = make_vec_env(config.env_id, config.n_envs, config.seed, config.env_kwargs, config.vec_env)
    eval_env = make_vec_env(config.env_id, 1, config.seed + 10_000, config.env_kwargs, "dummy",
                              conditions=config.eval_conditions)
    if config.vec_env == "batched":
        from stable_baselines3.common.vec_env import VecMonitor

        eval_env = VecMonitor(eval_env)  # the same wrapper type as the training env
    if config.normalize:
        env = VecNormalize(env, **config.normalize)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                **{k: v for k, v in config.normalize.items() if k != "norm_reward"})
    return env, eval_env


def learn(model, config, eval_env, out: Path, timesteps: int, reset: bool, progress: bool) -> int:
    callbacks, checkpoint = make_callbacks(out, config, eval_env, is_off_policy(type(model)))
    if config.normalize:
        sync = _SyncNormalization(eval_env)
        from stable_baselines3.common.callbacks import CallbackList

        callbacks = CallbackList([sync, callbacks])
    remaining = timesteps - (0 if reset else model.num_timesteps)
    model.learn(total_timesteps=max(remaining, 0), callback=callbacks, reset_num_timesteps=reset,
                progress_bar=progress, tb_log_name="run")
    checkpoint.save()
    save_model(model, out / "model.zip")
    venv = model.get_vec_normalize_env()
    if venv is not None:
        atomic_save(venv.save, out / "vecnormalize.pkl")
    print(f"trained {model.num_timesteps} steps -> {out / 'model.zip'}")
    return 0


class _SyncNormalization:
    """Copies the training VecNormalize statistics into the evaluation env before each evaluation."""

    def __new__(cls, eval_env):
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import sync_envs_normalization

        class Sync(BaseCallback):
            def _on_step(self) -> bool:
                sync_envs_normalization(self.training_env, eval_env)
                return True

        return Sync()


def resume(args) -> int:
    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(args.resume)
    folder = path.parent.parent if path.suffix == ".zip" else path
    config_file = folder / "config.json"
    latest_file = folder / "checkpoints" / "latest.json"
    if not config_file.is_file():
        raise TrainingError(f"--resume {path}: no config.json in {folder}")
    if not latest_file.is_file():
        raise TrainingError(f"--resume {path}: no checkpoint in {folder / 'checkpoints'}")
    config = RunConfig(**json.loads(config_file.read_text()))
    if args.timesteps is not None:
        config.timesteps = int(args.timesteps)
    latest = json.loads(latest_file.read_text())
    cls = algorithm(config.algo)
    env, eval_env = build_envs(config)
    if config.normalize and "vecnormalize" in latest:
        env = VecNormalize.load(str(folder / "checkpoints" / latest["vecnormalize"]), env.venv)
    model_path = folder / "checkpoints" / latest["model"]
    try:
        model = cls.load(str(model_path), env=env, device=config.device, tensorboard_log=str(folder / "tb"))
    except Exception as exc:  # a corrupt checkpoint: say which file
        raise TrainingError(f"cannot load checkpoint {model_path}: {exc}") from None
    if "replay_buffer" in latest:
        model.load_replay_buffer(str(folder / "checkpoints" / latest["replay_buffer"]))
    print(f"resuming {folder} at {model.num_timesteps} of {config.timesteps} steps")
    return learn(model, config, eval_env, folder, config.timesteps, reset=False, progress=not args.no_progress)
