"""Shared test helpers: env ids and settings, bit-identity and finiteness checks, model geometry.

Imported by the test modules (``from helpers import ...``; pytest puts this
folder on ``sys.path``). Fixtures, if any, go to ``conftest.py``.
"""

from __future__ import annotations

import math

import numpy as np

from orv_gym import ENV_IDS
from orv_gym.model.muscle import active_area, volume
from orv_gym.params import SystemParams

ORV = ENV_IDS["orv"]
MVS = ENV_IDS["mvs"]
IDS = (ORV, MVS)
VALVE = {env_id: valve for valve, env_id in ENV_IDS.items()}  # env id -> valve
MODES = ("direct", "residual", "threshold")
NOISE = {"angle_rad": 2.0e-3, "pressure_pa": 5.0e3}
RANDOMIZE = {
    "tip_mass": (0.9, 1.1),
    "precharge_pressure": (0.9, 1.1),
    "bulk_modulus": (0.8, 1.2),
    "nominal_flow": (0.9, 1.1),
}


def assert_same(a, b, where=""):
    """Bit-identical nested values (dicts, arrays, numbers, strings)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype, where
        assert np.array_equal(a, b), where
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def assert_finite_info(info, where=""):
    """Every number in an env's info dict (nested) is finite; flags and text are skipped."""
    for key, value in info.items():
        if isinstance(value, dict):
            assert_finite_info(value, f"{where}{key}.")
        elif isinstance(value, (bool, str, np.bool_)):
            continue
        elif isinstance(value, np.ndarray):
            assert np.all(np.isfinite(value)), f"info[{where}{key}] = {value}"
        else:
            assert isinstance(value, (int, float)), f"info[{where}{key}] has type {type(value)}"
            assert math.isfinite(value), f"info[{where}{key}] = {value}"


def bundle_volume(params: SystemParams, angle: float) -> tuple[float, float]:
    """(V(x_b), A_eff(x_b)) of one muscle at arm angle ``angle`` (x_b = x_b0 + r_p theta)."""
    mu, arm = params.muscle, params.arm
    xb = arm.bundle_offset_m + arm.lever_m * angle
    args = (mu.rest_length_m, mu.rest_radius_m, mu.a, mu.b)
    return volume(xb, *args), active_area(xb, *args)
