"""Train a Stable-Baselines3 agent on ORVArm-v0 / MVSArm-v0.

    python train.py --env orv_gym/ORVArm-v0 --algo sac --timesteps 200000 --seed 0 --out runs/orv_sac
    python train.py --resume runs/orv_sac            # continue from the last checkpoint
    python train.py --algo sac --seeds 0-4 --backend ray --out runs/orv_sac_seeds   # 5 seeds on Ray (orv_gym/sweeps)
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
import sys

from orv_gym import training as T
from orv_gym.sweeps import SweepError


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
    # sweeps (orv_gym/sweeps): several seeds of one configuration, locally or on Ray
    p.add_argument("--seeds", default=None,
                   help="train several seeds into --out/seed_<N> (e.g. 0-4 or 0,2,7) and summarize them")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="with --seeds: local (one after the other) or ray (one Ray task per seed)")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster to join (default: RAY_ADDRESS, else an embedded local instance)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        if args.seeds is not None or (args.resume and _is_sweep(args.resume)):
            from orv_gym.sweeps import seeds as S

            if args.resume:
                return S.resume_seeds(args.resume, args.backend, args.ray_address, progress=not args.no_progress)
            return S.train_seeds(args, S.parse_seeds(args.seeds), args.backend, args.ray_address)
        if args.backend != "local" or args.ray_address:
            raise SweepError("--backend ray / --ray-address run several seeds: add --seeds (e.g. --seeds 0-4)")
        if args.resume:
            return resume(args)
        return train(args)
    except (T.TrainingError, SweepError) as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2


def _is_sweep(path: str) -> bool:
    from pathlib import Path

    return (Path(path) / "seeds.json").is_file()


# train, resume, build_envs, learn live in orv_gym/training.py (importable by the sweeps)
train, resume, build_envs, learn, T_kwargs = T.train, T.resume, T.build_envs, T.learn, T.T_kwargs


if __name__ == "__main__":
    raise SystemExit(main())
