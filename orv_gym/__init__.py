"""orv_gym: hydraulic artificial-muscle arm with orderly recruitment (ORV) and multi-valve (MVS) drives.

Importing the package registers the Gymnasium environments
``orv_gym/ORVArm-v0`` and ``orv_gym/MVSArm-v0``; :data:`ENV_IDS` (valve ->
env id) is the one list of them.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

DEFAULT_EPISODE_STEPS = 500  # the study's 0.5 s rise at the default 1 ms agent period
ENV_IDS = {"orv": "orv_gym/ORVArm-v0", "mvs": "orv_gym/MVSArm-v0"}  # valve -> registered env id
VALVES = tuple(ENV_IDS)

for _valve, _env_id in ENV_IDS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point=f"orv_gym.envs.{_valve}_arm:{_valve.upper()}ArmEnv",
            vector_entry_point=f"orv_gym.envs.vector:make_{_valve}_vector",
            max_episode_steps=DEFAULT_EPISODE_STEPS,
        )
