"""Start, resume and run a training: :func:`train`, :func:`resume`, :func:`learn`.

``train(args)`` and ``resume(args)`` take the command line's namespace
(:func:`orv_gym.cli.train.build_parser`); every error is a
:class:`~orv_gym.training.config.TrainingError` raised before anything is
written.
"""

from __future__ import annotations

import json
from argparse import Namespace
from pathlib import Path

from ..algorithms import is_off_policy
from ..atomic_files import atomic_save, atomic_write_text
from .callbacks import LATEST_FILE, make_callbacks, save_model
from .config import (
    RunConfig,
    TrainingError,
    algorithm,
    check_algo_kwargs,
    constructor_kwargs,
    default_eval_conditions,
    hyperparams_path,
    library_versions,
    load_hyperparams,
    parse_env_kwargs,
    vec_env_wrapper,
    wall_clock,
)
from .envs import build_envs


def resolve_config(args: Namespace) -> tuple[type, RunConfig]:
    """(algorithm class, run configuration) from the command line and the hyperparameter file."""
    cls = algorithm(args.algo)
    hp = load_hyperparams(args.hyperparams, args.env, args.algo.lower())
    env_kwargs = {**(hp.pop("env_kwargs", None) or {}), **parse_env_kwargs(args.env_kwargs)}
    timesteps = int(args.timesteps if args.timesteps is not None else hp.pop("n_timesteps", 100000))
    hp.pop("n_timesteps", None)
    n_envs = int(args.n_envs if args.n_envs is not None else hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    normalize = hp.pop("normalize", None)
    normalize = {"norm_obs": True, "norm_reward": False} if normalize is True else (normalize or None)
    policy = hp.pop("policy", "MlpPolicy")
    wrapper = hp.pop("vec_env_wrapper", None)
    vec_env_wrapper(wrapper, str(hyperparams_path(args.hyperparams, args.algo.lower())))  # fail here if bad
    check_algo_kwargs(cls, hp)
    if timesteps <= 0 or n_envs <= 0:
        raise TrainingError(f"--timesteps and --n-envs must be > 0, got {timesteps} and {n_envs}")
    out = Path(args.out or f"runs/{args.env.split('/')[-1]}_{args.algo.lower()}_{args.seed}")
    if (out / "config.json").exists():
        raise TrainingError(f"{out} already holds a run; use --resume {out} or another --out")
    config = RunConfig(
        env_id=args.env, algo=args.algo.lower(), timesteps=timesteps, seed=args.seed, n_envs=n_envs,
        vec_env=args.vec_env, env_kwargs=env_kwargs, algo_kwargs=hp, policy=policy, normalize=normalize,
        eval_freq=args.eval_freq, eval_conditions=default_eval_conditions(_units(env_kwargs)), save_freq=args.save_freq,
        device=args.device, out=str(out), hyperparams_file=str(hyperparams_path(args.hyperparams, args.algo.lower())),
        versions=library_versions(), started=wall_clock(), vec_env_wrapper=wrapper,
    )
    return cls, config


def _units(env_kwargs: dict) -> int:
    """The run's bundle size (``units`` env kwarg, default 2); a bad value is left to the env's own error."""
    units = env_kwargs.get("units", 2)
    return units if isinstance(units, int) and not isinstance(units, bool) else 2


#: torch threads unless --torch-threads says otherwise: one is fastest for these small MLPs
AUTO_TORCH_THREADS = 1  # the small MLPs here: one thread is fastest (benchmarks/results/bench_threads.json)


def set_torch_threads(requested: int | None) -> int:
    """Set torch's intra-op threads: ``requested`` (> 0) or, for 0 / None, :data:`AUTO_TORCH_THREADS`."""
    import torch

    threads = int(requested) if requested else AUTO_TORCH_THREADS
    torch.set_num_threads(threads)
    return threads


def train(args: Namespace) -> int:
    """A new run into ``args.out``: config.json first, then logs, checkpoints and the models."""
    cls, config = resolve_config(args)
    set_torch_threads(getattr(args, "torch_threads", 0))
    env, eval_env = build_envs(config)
    from stable_baselines3.common.utils import set_random_seed

    out = Path(config.out)
    set_random_seed(config.seed)
    model = cls(
        config.policy, env, seed=config.seed, device=config.device, tensorboard_log=str(out / "tb"), verbose=0,
        **constructor_kwargs(config.algo_kwargs),
    )
    atomic_write_text(out / "config.json", json.dumps(config.to_json(), indent=2))
    return learn(model, config, eval_env, out, config.timesteps, reset=True, progress=not args.no_progress)


def learn(model, config: RunConfig, eval_env, out: Path, timesteps: int, reset: bool, progress: bool) -> int:
    """Train ``model`` up to ``timesteps`` steps in all, then the last checkpoint and the final model."""
    callbacks, checkpoint = make_callbacks(out, config, eval_env, is_off_policy(type(model)))
    remaining = timesteps - (0 if reset else model.num_timesteps)
    model.learn(total_timesteps=max(remaining, 0), callback=callbacks, reset_num_timesteps=reset,
                progress_bar=progress, tb_log_name="run")
    checkpoint.save()
    save_model(model, out / "model.zip")
    venv = model.get_vec_normalize_env()
    if venv is not None:
        atomic_save(out / "vecnormalize.pkl", venv.save)
    print(f"trained {model.num_timesteps} steps -> {out / 'model.zip'}")
    return 0


def resume(args: Namespace) -> int:
    """Continue the run ``args.resume`` (a run folder or its checkpoints/model_N.zip) from its last checkpoint."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(args.resume)
    folder = path.parent.parent if path.suffix == ".zip" else path
    config_file = folder / "config.json"
    latest_file = folder / "checkpoints" / LATEST_FILE
    if not config_file.is_file():
        raise TrainingError(f"--resume {path}: no config.json in {folder}")
    if not latest_file.is_file():
        raise TrainingError(f"--resume {path}: no checkpoint in {folder / 'checkpoints'}")
    config = RunConfig(**json.loads(config_file.read_text()))
    if args.timesteps is not None:
        config.timesteps = int(args.timesteps)
    latest = json.loads(latest_file.read_text())
    cls = algorithm(config.algo)
    set_torch_threads(getattr(args, "torch_threads", 0))
    env, eval_env = build_envs(config)
    if config.normalize and "vecnormalize" in latest:
        env = VecNormalize.load(str(folder / "checkpoints" / latest["vecnormalize"]), env.venv)
    model_path = folder / "checkpoints" / latest["model"]
    try:
        model = cls.load(str(model_path), env=env, device=config.device, tensorboard_log=str(folder / "tb"))
    except Exception as exc:  # a corrupt checkpoint: say which file
        raise TrainingError(f"cannot load checkpoint {model_path}: {exc}") from None
    if "replay_buffer" in latest and isinstance(model, OffPolicyAlgorithm):
        model.load_replay_buffer(str(folder / "checkpoints" / latest["replay_buffer"]))
    print(f"resuming {folder} at {model.num_timesteps} of {config.timesteps} steps")
    return learn(model, config, eval_env, folder, config.timesteps, reset=False, progress=not args.no_progress)
