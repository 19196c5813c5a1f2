"""Policies to evaluate, in one import: specs, their parsing, loading trained models, and actors (obs -> action).

The code is in four modules, lowest first; this one re-exports their public
names so that ``from orv_gym.evaluation.policies import ...`` keeps working:

* :mod:`.policy_spec` - :class:`PolicySpec`, the baseline's spec, the checks across an evaluation's specs;
* :mod:`.model_loading` - run folders (the training's and the RL Zoo's) read into specs, the models loaded;
* :mod:`.spec_parsing` - the command line's spec syntax (``baseline:kth=K``, paths, ``--policies`` lists);
* :mod:`.actors` - the envs and the actors every roll-out uses.
"""

from .actors import Actor, check_policy, make_actor, make_env
from .model_loading import (
    MODEL_CACHE,
    MODEL_FILES,
    SEEDS_MANIFEST,
    canonical_env_id,
    learned_spec,
    load_model,
    seed_runs,
    zoo_yaml,
)
from .policy_spec import (
    DEFAULT_UNITS,
    FORCED_ENV_KWARGS,
    MAX_UNITS,
    RANDOMIZATION_ENV_KWARGS,
    PolicySpec,
    baseline_label,
    baseline_spec,
    env_version_of,
    evaluation_env_kwargs,
    unique_labels,
    units_of,
)
from .spec_parsing import SPEC_KINDS, SpecKind, parse_policies, parse_policy, split_policy_list

__all__ = [
    "DEFAULT_UNITS", "FORCED_ENV_KWARGS", "MAX_UNITS", "MODEL_CACHE", "MODEL_FILES", "RANDOMIZATION_ENV_KWARGS",
    "SEEDS_MANIFEST", "SPEC_KINDS", "Actor", "PolicySpec", "SpecKind", "baseline_label", "baseline_spec",
    "canonical_env_id", "check_policy", "env_version_of", "evaluation_env_kwargs", "learned_spec", "load_model",
    "make_actor", "make_env", "parse_policies", "parse_policy", "seed_runs", "split_policy_list", "unique_labels",
    "units_of", "zoo_yaml",
]
