"""Training of Stable-Baselines3 agents on the ORVArm / MVSArm envs (the logic behind ``train.py`` / ``orv-train``).

``from orv_gym.training import train, resume`` runs a training from a
command-line namespace (:func:`orv_gym.cli.train.build_parser`). A run folder
holds everything needed to reproduce or resume a run::

    config.json          resolved configuration + library versions (written first)
    model.zip            the final model (atomic write)
    best_model.zip       the best model by the periodic evaluation (atomic write)
    vecnormalize.pkl     VecNormalize statistics, when used (atomic write)
    checkpoints/         periodic checkpoints + latest.json (atomic writes)
    tb/                  TensorBoard logs
    eval/                evaluations.npz (returns) and tracking.json (IAE, efficiency) of every periodic evaluation

Modules: :mod:`.config` (hyperparameters, env kwargs, :class:`RunConfig`),
:mod:`.envs` (vectorized envs), :mod:`.callbacks` (checkpoints and the best
model), :mod:`.run` (train, resume, learn).
"""

from ..algorithms import algorithms, is_off_policy
from .callbacks import (
    AtomicCheckpointCallback,
    SaveBestModel,
    TrackingEvalCallback,
    make_callbacks,
    read_tracking,
    save_model,
)
from .config import (
    HYPERPARAMS_DIR,
    HYPERPARAMS_FILE,
    RunConfig,
    TrainingError,
    algorithm,
    hyperparams_path,
    load_hyperparams,
    parse_env_kwargs,
)
from .envs import FixedConditions, build_envs, make_vec_env
from .run import learn, resolve_config, resume, train

__all__ = [
    "HYPERPARAMS_DIR", "HYPERPARAMS_FILE", "AtomicCheckpointCallback", "FixedConditions", "RunConfig",
    "SaveBestModel", "TrainingError", "algorithm", "algorithms", "build_envs", "hyperparams_path", "is_off_policy",
    "TrackingEvalCallback", "learn", "load_hyperparams", "make_callbacks", "make_vec_env", "parse_env_kwargs",
    "read_tracking", "resolve_config", "resume", "save_model", "train",
]
