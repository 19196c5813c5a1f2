"""orv_gym: hydraulic artificial-muscle arm with orderly recruitment (ORV) and multi-valve (MVS) drives.

Importing the package registers the Gymnasium environments
``orv_gym/ORVArm-v0`` and ``orv_gym/MVSArm-v0``.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

DEFAULT_EPISODE_STEPS = 500  # the study's 0.5 s rise at the default 1 ms agent period

for _env_id, _entry, _vector in (
    ("orv_gym/ORVArm-v0", "orv_gym.envs.orv_arm:ORVArmEnv", "orv_gym.envs.vector:make_orv_vector"),
    ("orv_gym/MVSArm-v0", "orv_gym.envs.mvs_arm:MVSArmEnv", "orv_gym.envs.vector:make_mvs_vector"),
):
    if _env_id not in registry:
        register(
            id=_env_id, entry_point=_entry, vector_entry_point=_vector, max_episode_steps=DEFAULT_EPISODE_STEPS
        )
