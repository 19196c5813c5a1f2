"""Command line ``orv-train`` / ``python train.py``: train a Stable-Baselines3 agent on ORVArm / MVSArm.

    python train.py                            # the README's recipe: PPO, the learned k_th schedule, batched envs
    orv-train --algo sac --timesteps 200000 --seed 0 --out runs/orv_sac   # SAC's defaults: a residual policy
    orv-train --env-kwargs action_mode=residual                           # PPO, residual mode
    orv-train --resume runs/orv_sac            # continue from the last checkpoint
    orv-train --algo sac --seeds 0-4 --backend ray --out runs/orv_sac_seeds   # 5 seeds on Ray (orv_gym.sweeps)
    tensorboard --logdir runs/orv_sac/tb

With no arguments it trains what the README's learned-control results were trained with: PPO
(orv_gym/hyperparams/ppo.yml) in threshold mode (every 5 ms the policy sets the baseline's priming
threshold k_th) on orv_gym/ORVArm-v1, 500 000 steps on 8 arms stepped in one compiled call (--vec-env batched).
Defaults per env id and algorithm ship with the package (orv_gym/hyperparams/<algo>.yml, the RL Zoo's
layout, env kwargs included: PPO's train the learned k_th schedule, SAC's, TD3's and TQC's a residual
policy on top of the baseline controller, all at a 5 ms agent period); --hyperparams takes such a file
(the one rl_zoo3.train --conf-file reads) or a folder of them. The run folder gets the resolved
config and library versions first, then TensorBoard logs, evaluations, atomic
checkpoints (model, VecNormalize statistics, replay buffer) and the final and
best models; see orv_gym.training.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .. import ENV_IDS
from ..sweeps import SweepError
from ..training import TrainingError, resume, train
from ..training.config import DEFAULT_ALGO, DEFAULT_VEC_ENV
from .arguments import integer


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default=ENV_IDS["orv"], help="env id (default: %(default)s, the latest version)")
    p.add_argument("--algo", default=DEFAULT_ALGO,
                   help="ppo, sac, td3, ... (sb3-contrib's when installed; default: %(default)s, the README's recipe)")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: from the hyperparameters)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: from the hyperparameters)")
    p.add_argument("--vec-env", choices=("dummy", "subproc", "batched"), default=DEFAULT_VEC_ENV,
                   help="batched (all envs in one compiled call; the default) or SB3's dummy / subproc")
    p.add_argument("--env-kwargs", default=None,
                   help="JSON object or k=v,k=v, merged over the hyperparameters' env_kwargs")
    p.add_argument("--hyperparams", default=None,
                   help="RL Zoo-style YAML (env id or default -> hyperparameters) or a folder of <algo>.yml "
                        "(default: the shipped orv_gym/hyperparams/)")
    p.add_argument("--eval-freq", type=int, default=10000, help="env steps between evaluations (0: none)")
    p.add_argument("--save-freq", type=int, default=20000, help="env steps between checkpoints (0: none)")
    p.add_argument("--resume", default=None, help="run folder (or its checkpoints/model_N.zip) to continue")
    p.add_argument("--out", default=None, help="run folder (default: runs/<env>_<algo>_<seed>)")
    p.add_argument("--device", default="auto", help="torch device: auto, cpu, cuda")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--torch-threads", type=integer(0), default=0,
                   help="torch CPU threads (default 0: auto, 1 thread - the small MLPs here train fastest on one; "
                        "benchmarks/results/bench_threads.json)")
    # sweeps (orv_gym.sweeps): several seeds of one configuration, locally or on Ray
    p.add_argument("--seeds", default=None,
                   help="train several seeds into --out/seed_<N> (e.g. 0-4 or 0,2,7) and summarize them")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="with --seeds: local (one after the other) or ray (one Ray task per seed)")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster to join (default: RAY_ADDRESS, else an embedded local instance)")
    return p


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.seeds is not None or (args.resume and _is_sweep(args.resume)):
            from ..sweeps import seeds

            if args.resume:
                return seeds.resume_seeds(args.resume, args.backend, args.ray_address, progress=not args.no_progress)
            return seeds.train_seeds(args, seeds.parse_seeds(args.seeds), args.backend, args.ray_address)
        if args.backend != "local" or args.ray_address:
            raise SweepError("--backend ray / --ray-address run several seeds: add --seeds (e.g. --seeds 0-4)")
        return resume(args) if args.resume else train(args)
    except (TrainingError, SweepError) as exc:
        print(f"train: error: {exc}", file=sys.stderr)
        return 2


def _is_sweep(path: str) -> bool:
    """A multi-seed root folder (its manifest seeds.json), not a single run."""
    from pathlib import Path

    return (Path(path) / "seeds.json").is_file()


if __name__ == "__main__":
    raise SystemExit(main())
