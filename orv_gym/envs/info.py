"""The environments' ``info``: one fixed set of keys with numpy values, at every reset and every step.

TorchRL (``GymEnv(...).auto_register_info_dict()``), Gymnasium's vector envs
and the batched env stack infos key by key and build one spec (dtype, shape)
per key from the first infos they see, so every key is present from the
reset on, always with the same numpy type: an ``np.float64``, ``np.int64`` or
``np.bool_`` scalar, or a float64 array of a fixed shape. What would be text
or a nested dict is flat and numeric:

* ``status_code``: the step's status, an index into :data:`STATUS_NAMES`
  (0, ``"ok"``, at reset; :func:`status_name` gives the text);
* ``task_*``: the episode's task (:data:`TASK_KEYS`);
* ``randomization_*``: the factor drawn for every parameter that ``randomize``
  can scale (:data:`RANDOMIZABLE`), 1.0 for one not randomized;
* ``fault_*``: the episode's fault draws, the neutral value of
  :data:`FAULT_NEUTRAL` for a fault not configured (+inf, never, for the
  time of a fault that does not come; not NaN, which equals nothing, not
  even itself, and so fails Gymnasium's determinism check of the infos).

The episode part (task, randomization, faults) is built once per reset by
:func:`episode_info` and is in every info of the episode (``buffers.step_info``
copies a template holding it): its values are immutable numpy scalars, so
the infos may share them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..model import layout as L
from ..tasks import ArmTask

#: status_code -> name: the model's status codes 0, 1, 2 in order
STATUS_NAMES: tuple[str, ...] = tuple(L.STATUS_NAMES[code] for code in range(len(L.STATUS_NAMES)))
#: fault_muscle_kind -> name: 0 when no muscle fault is configured
MUSCLE_FAULT_KINDS: tuple[str, ...] = ("none", "leak", "burst")
#: randomize kwarg's factor name -> the dotted parameter it multiplies
RANDOMIZABLE = {
    "tip_mass": "arm.tip_mass_kg",
    "precharge_pressure": "power.precharge_pressure_pa",
    "bulk_modulus": "muscle.bulk_modulus_pa",
    "nominal_flow": "valve.nominal_flow_m3_s",
}

#: the per-step part, in order
STEP_KEYS: tuple[str, ...] = (
    "time_s", "angle_rad", "rate_rad_s", "reference_rad", "error_rad", "supply_pressure_pa",
    "muscle_pressures_pa", "spool_m", "valve_command_v", "recruitment_state", "priming", "kth",
    "step_iae_rad_s", "work_j", "energy_in_j", "energy_supply_j", "control_steps", "status_code",
)
#: the episode's task, in order
TASK_KEYS: tuple[str, ...] = ("task_dtheta_deg", "task_mass_kg", "task_period_s", "task_hold_s")
#: the randomization factors drawn per episode, in order
RANDOMIZATION_KEYS: tuple[str, ...] = tuple(f"randomization_{name}" for name in RANDOMIZABLE)
#: fault info key -> its value when that fault is not configured (its type is the key's type)
FAULT_NEUTRAL: dict[str, np.generic] = {
    "fault_muscle_unit": np.int64(0),  # the failed unit, 1-based; 0: none
    "fault_muscle_kind": np.int64(0),  # index into MUSCLE_FAULT_KINDS
    "fault_muscle_onset_s": np.float64(np.inf),  # never
    "fault_muscle_skip": np.False_,  # the MVS baseline takes the failed unit out of its order
    "fault_angle_bias_rad": np.float64(0.0),
    "fault_pressure_bias_pa": np.float64(0.0),
    "fault_supply_droop": np.float64(1.0),
    "fault_valve_flow_factor": np.float64(1.0),
    "fault_valve_hysteresis_factor": np.float64(1.0),
    "fault_payload_factor": np.float64(1.0),
    "fault_payload_time_s": np.float64(np.inf),  # never
}
#: every entry that holds for a whole episode, in order
EPISODE_KEYS: tuple[str, ...] = TASK_KEYS + RANDOMIZATION_KEYS + tuple(FAULT_NEUTRAL)
EPISODE_DTYPES: dict[str, np.dtype] = {
    **{key: np.dtype(np.float64) for key in TASK_KEYS + RANDOMIZATION_KEYS},
    **{key: value.dtype for key, value in FAULT_NEUTRAL.items()},
}
#: every info, reset and step, has these keys in this order
INFO_KEYS: tuple[str, ...] = STEP_KEYS + EPISODE_KEYS  # every info, reset and step, has these keys in this order


def status_name(code: int) -> str:
    """The name of a ``status_code`` ("ok", "muscle_strain_out_of_range", "non_finite_state")."""
    return STATUS_NAMES[code]


def task_from_info(info: Mapping[str, Any]) -> dict[str, float]:
    """The episode's task from an info (one env) as Python floats: dtheta_deg, mass_kg, period_s, hold_s."""
    return {key.removeprefix("task_"): float(info[key]) for key in TASK_KEYS}


def task_info(task: ArmTask) -> dict[str, np.generic]:
    return {
        "task_dtheta_deg": np.float64(task.rise_deg),
        "task_mass_kg": np.float64(task.tip_mass_kg),
        "task_period_s": np.float64(task.period_s),
        "task_hold_s": np.float64(task.hold_s),
    }


def randomization_info(factors: Mapping[str, float]) -> dict[str, np.generic]:
    """Every randomizable parameter's factor (``factors`` holds the drawn ones; the rest are 1)."""
    return {key: np.float64(factors.get(name, 1.0)) for key, name in zip(RANDOMIZATION_KEYS, RANDOMIZABLE)}


def fault_info(draws: Mapping[str, Any], muscle_skip: bool) -> dict[str, np.generic]:
    """The fault keys from the env's draws (``muscle_kind`` as its code), neutral values for the rest."""
    info = dict(FAULT_NEUTRAL)
    for name, value in draws.items():
        key = f"fault_{name}"
        if key not in FAULT_NEUTRAL:
            raise KeyError(f"fault draw {name!r} has no info key")
        if name == "muscle_kind":
            value = MUSCLE_FAULT_KINDS.index(value)
        info[key] = type(FAULT_NEUTRAL[key])(value)
    info["fault_muscle_skip"] = np.bool_(muscle_skip)
    return info


def episode_info(
    task: ArmTask, factors: Mapping[str, float], draws: Mapping[str, Any], muscle_skip: bool
) -> dict[str, np.generic]:
    """The info entries that hold for the whole episode, in the order of :data:`EPISODE_KEYS`."""
    return {**task_info(task), **randomization_info(factors), **fault_info(draws, muscle_skip)}
