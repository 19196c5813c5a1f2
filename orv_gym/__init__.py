"""orv_gym: hydraulic artificial-muscle arm with orderly recruitment (ORV) and multi-valve (MVS) drives.

Importing the package registers the Gymnasium environments
``orv_gym/ORVArm-vN`` and ``orv_gym/MVSArm-vN`` for every dynamics version
of :mod:`orv_gym.versions`; :data:`ENV_IDS` (valve -> env id) names the
latest, :data:`ENV_IDS_BY_VERSION` every one. ``__version__`` is the
installed package's version, the one ``pyproject.toml`` declares.
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _installed_version

from gymnasium.envs.registration import register, registry

from .versions import LATEST_VERSION, VERSIONS, env_id

try:
    __version__ = _installed_version("orv_gym")  # single source: pyproject.toml's [project] version
except PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"

DEFAULT_EPISODE_STEPS = 500  # the study's 0.5 s rise at the default 1 ms agent period
VALVES = ("orv", "mvs")
#: env version -> valve -> the registered env id, every version
ENV_IDS_BY_VERSION = {version: {valve: env_id(valve, version) for valve in VALVES} for version in VERSIONS}
#: valve -> the latest registered env id
ENV_IDS = ENV_IDS_BY_VERSION[LATEST_VERSION]  # valve -> the latest registered env id

for _version, _ids in ENV_IDS_BY_VERSION.items():
    for _valve, _env_id in _ids.items():
        if _env_id not in registry:
            register(
                id=_env_id,
                entry_point=f"orv_gym.envs.{_valve}_arm:{_valve.upper()}ArmEnv",
                vector_entry_point=f"orv_gym.envs.vector:make_{_valve}_vector",
                max_episode_steps=DEFAULT_EPISODE_STEPS,
                kwargs={"version": _version},
            )
