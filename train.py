"""Train a Stable-Baselines3 agent on ORVArm-v0 / MVSArm-v0.

    python train.py --env orv_gym/ORVArm-v0 --algo sac --timesteps 200000 --seed 0 --out runs/orv_sac
    python train.py --resume runs/orv_sac            # continue from the last checkpoint
    tensorboard --logdir runs/orv_sac/tb

Defaults per env id and algorithm live in agents/hyperparams.yml (env kwargs
included: the shipped defaults train a residual policy on top of the study's
controller at a 5 ms agent period). The run folder gets the resolved config
and library versions first, then TensorBoard logs, evaluations, atomic
checkpoints (model, VecNormalize statistics, replay buffer) and the final and
best models; see orv_gym/training.py.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from orv_gym import training as T


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="orv_gym/ORVArm-v0", help="env id (default: %(default)s)")
    p.add_argument("--algo", default="sac", help="ppo, sac, td3, ... (sb3-contrib's when installed)")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: from the hyperparameters)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: from the hyperparameters)")
    p.add_argument("--vec-env", choices=("dummy", "subproc", "batched"), default="dummy",
                   help="dummy / subproc (SB3) or batched (all envs in one compiled call)")
    p.add_argument("--env-kwargs", default=None, help='JSON object or k=v,k=v, merged over the hyperparameters\' env_kwargs')
    p.add_argument("--hyperparams", default=None, help="YAML file (default: agents/hyperparams.yml)")
    p.add_argument("--eval-freq", type=int, default=10000, help="env steps between evaluations (0: none)")
    p.add_argument("--save-freq", type=int, default=20000, help="env steps between checkpoints (0: none)")
    p.add_argument("--resume", default=None, help="run folder (or its checkpoints/model_N.zip) to continue")
    p.add_argument("--out", default=None, help="run folder (default: runs/<env>_<algo>_<seed>)")
    p.add_argument("--device", default="auto", help="torch device: auto, cpu, cuda")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        if args.resume:
            return resume(args)
        return train(args)
    except T.TrainingError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2


def train(args) -> int:
    # 1. resolve the configuration (every error before anything is written)
    cls = T.algorithm(args.algo)
    hp = T.load_hyperparams(args.hyperparams, args.env, args.algo.lower())
    env_kwargs = {**hp.pop("env_kwargs", {}), **T.parse_env_kwargs(args.env_kwargs)}
    timesteps = int(args.timesteps if args.timesteps is not None else hp.pop("n_timesteps", 100000))
    hp.pop("n_timesteps", None)
    n_envs = int(args.n_envs if args.n_envs is not None else hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    normalize = hp.pop("normalize", None)
    normalize = {"norm_obs": True, "norm_reward": False} if normalize is True else (normalize or None)
    policy = hp.pop("policy", "MlpPolicy")
    T.check_algo_kwargs(cls, hp)
    if timesteps <= 0 or n_envs <= 0:
        raise T.TrainingError(f"--timesteps and --n-envs must be > 0, got {timesteps} and {n_envs}")
    out = Path(args.out or f"runs/{args.env.split('/')[-1]}_{args.algo.lower()}_{args.seed}")
    if (out / "config.json").exists():
        raise T.TrainingError(f"{out} already holds a run; use --resume {out} or another --out")
    config = T.RunConfig(
        env_id=args.env, algo=args.algo.lower(), timesteps=timesteps, seed=args.seed, n_envs=n_envs,
        vec_env=args.vec_env, env_kwargs=env_kwargs, algo_kwargs=hp, policy=policy, normalize=normalize,
        eval_freq=args.eval_freq, eval_conditions=T.default_eval_conditions(), save_freq=args.save_freq,
        device=args.device, out=str(out), hyperparams_file=str(args.hyperparams or T.HYPERPARAMS_FILE),
        versions=T.library_versions(), started=T.wall_clock(),
    )
    env, eval_env = build_envs(config)

    # 2. the model
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(config.seed)
    model = cls(
        policy, env, seed=config.seed, device=config.device, tensorboard_log=str(out / "tb"), verbose=0,
        **T_kwargs(config.algo_kwargs),
    )
    T.atomic_write_text(out / "config.json", json.dumps(config.to_json(), indent=2))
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


def build_envs(config: T.RunConfig):
    from stable_baselines3.common.vec_env import VecNormalize

    env = T.make_vec_env(config.env_id, config.n_envs, config.seed, config.env_kwargs, config.vec_env)
    eval_env = T.make_vec_env(config.env_id, 1, config.seed + 10_000, config.env_kwargs, "dummy",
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
    callbacks, checkpoint = T.make_callbacks(out, config, eval_env, T.is_off_policy(type(model)))
    if config.normalize:
        sync = _SyncNormalization(eval_env)
        from stable_baselines3.common.callbacks import CallbackList

        callbacks = CallbackList([sync, callbacks])
    remaining = timesteps - (0 if reset else model.num_timesteps)
    model.learn(total_timesteps=max(remaining, 0), callback=callbacks, reset_num_timesteps=reset,
                progress_bar=progress, tb_log_name="run")
    checkpoint.save()
    T.save_model(model, out / "model.zip")
    venv = model.get_vec_normalize_env()
    if venv is not None:
        T.atomic_save(venv.save, out / "vecnormalize.pkl")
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
        raise T.TrainingError(f"--resume {path}: no config.json in {folder}")
    if not latest_file.is_file():
        raise T.TrainingError(f"--resume {path}: no checkpoint in {folder / 'checkpoints'}")
    config = T.RunConfig(**json.loads(config_file.read_text()))
    if args.timesteps is not None:
        config.timesteps = int(args.timesteps)
    latest = json.loads(latest_file.read_text())
    cls = T.algorithm(config.algo)
    env, eval_env = build_envs(config)
    if config.normalize and "vecnormalize" in latest:
        env = VecNormalize.load(str(folder / "checkpoints" / latest["vecnormalize"]), env.venv)
    model_path = folder / "checkpoints" / latest["model"]
    try:
        model = cls.load(str(model_path), env=env, device=config.device, tensorboard_log=str(folder / "tb"))
    except Exception as exc:  # a corrupt checkpoint: say which file
        raise T.TrainingError(f"cannot load checkpoint {model_path}: {exc}") from None
    if "replay_buffer" in latest:
        model.load_replay_buffer(str(folder / "checkpoints" / latest["replay_buffer"]))
    print(f"resuming {folder} at {model.num_timesteps} of {config.timesteps} steps")
    return learn(model, config, eval_env, folder, config.timesteps, reset=False, progress=not args.no_progress)


if __name__ == "__main__":
    raise SystemExit(main())
