"""Faults and disturbances of the environments (all off by default, all drawn from ``np_random``).

``faults`` env kwarg, a dict with any of::

    muscle:       {"unit": k (1-based), "kind": "leak" | "burst", "size": 0.05, "onset_s": 0.0 or (lo, hi),
                   "skip": True}   # a leak orifice to the reservoir of `size` x a full port opening
                                   # ("burst": 10 port openings: the muscle cannot hold pressure);
                                   # "skip": the MVS baseline vents the failed unit's valve and
                                   # recruits the next unit in its place (the ORV cannot skip)
    sensor_bias:  {"angle_rad": b, "pressure_pa": b}   # constant offsets, value or (lo, hi)
    supply_droop: f or (lo, hi)    # the accumulator pre-charge is f x nominal (f < 1)
    payload:      {"factor": f or (lo, hi), "time_s": t or (lo, hi)}   # the tip mass steps mid-episode
    valve:        {"flow_factor": f, "hysteresis_factor": f}           # a degraded valve (values or ranges)

The baseline controller keeps the nominal model; it learns of a muscle fault
only through the ``skip`` option (it is told at the fault's onset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .ranges import value_or_range

BURST_PORTS = 10.0  # a burst muscle vents through ten port openings
NAMED_SCENARIOS: dict[str, dict[str, Any]] = {
    "none": {},
    "burst_unit1": {"muscle": {"unit": 1, "kind": "burst", "onset_s": 0.0, "skip": True}},
    "burst_unit1_noskip": {"muscle": {"unit": 1, "kind": "burst", "onset_s": 0.0, "skip": False}},
    "leak_unit2": {"muscle": {"unit": 2, "kind": "leak", "size": 0.05, "onset_s": 0.0, "skip": False}},
    "payload_step": {"payload": {"factor": (0.8, 1.2), "time_s": (0.1, 0.4)}},
    "supply_droop": {"supply_droop": 0.85},
    "degraded_valve": {"valve": {"flow_factor": 0.5, "hysteresis_factor": 2.0}},
    "sensor_bias": {"sensor_bias": {"angle_rad": 0.005, "pressure_pa": 5e3}},
}


def _value_or_range(name: str, value: Any, lo_ok: float = -math.inf) -> tuple[float, float]:
    return value_or_range(f"faults: {name}", value, lo_ok)


@dataclass(frozen=True)
class FaultConfig:
    muscle_unit: int | None = None  # 0-based
    muscle_kind: str = "leak"
    muscle_size: float = 0.05
    muscle_onset: tuple[float, float] = (0.0, 0.0)
    muscle_skip: bool = False
    angle_bias: tuple[float, float] = (0.0, 0.0)
    pressure_bias: tuple[float, float] = (0.0, 0.0)
    supply_droop: tuple[float, float] | None = None
    payload_factor: tuple[float, float] | None = None
    payload_time: tuple[float, float] = (0.0, 0.0)
    flow_factor: tuple[float, float] | None = None
    hysteresis_factor: tuple[float, float] | None = None

    @property
    def any_sensor_bias(self) -> bool:
        return any(v != 0.0 for v in (*self.angle_bias, *self.pressure_bias))


def _sub(faults: dict[str, Any], key: str) -> dict[str, Any]:
    value = faults[key]
    if not isinstance(value, dict):
        raise ValueError(f"faults: {key} must be a dict, got {value!r}")
    return dict(value)


def parse_faults(faults: dict[str, Any] | str | None, n_units: int) -> FaultConfig:
    """Validate the ``faults`` kwarg (a dict, or a name from NAMED_SCENARIOS)."""
    if faults is None:
        return FaultConfig()
    if isinstance(faults, str):
        if faults not in NAMED_SCENARIOS:
            raise ValueError(f"unknown fault scenario {faults!r}; known: {sorted(NAMED_SCENARIOS)}")
        faults = NAMED_SCENARIOS[faults]
    if not isinstance(faults, dict):
        raise ValueError(f"faults must be a dict or a scenario name, got {faults!r}")
    known = {"muscle", "sensor_bias", "supply_droop", "payload", "valve"}
    unknown = set(faults) - known
    if unknown:
        raise ValueError(f"unknown fault(s) {sorted(unknown)}; known: {sorted(known)}")
    kw: dict[str, Any] = {}
    if "muscle" in faults:
        m = _sub(faults, "muscle")
        bad = set(m) - {"unit", "kind", "size", "onset_s", "skip"}
        if bad:
            raise ValueError(f"unknown muscle-fault key(s) {sorted(bad)}")
        unit = m.get("unit")
        if not (isinstance(unit, int) and not isinstance(unit, bool) and 1 <= unit <= n_units):
            raise ValueError(f"faults: muscle unit must be an int in 1..{n_units}, got {unit!r}")
        kind = m.get("kind", "leak")
        if kind not in ("leak", "burst"):
            raise ValueError(f"faults: muscle kind must be 'leak' or 'burst', got {kind!r}")
        size = m.get("size", 0.05)
        if not (isinstance(size, (int, float)) and math.isfinite(size) and size > 0):
            raise ValueError(f"faults: muscle leak size must be > 0 (fraction of a port opening), got {size!r}")
        skip = m.get("skip", False)
        if not isinstance(skip, (bool, np.bool_)):
            raise ValueError(f"faults: muscle skip must be True or False, got {skip!r}")
        kw.update(muscle_unit=unit - 1, muscle_kind=kind, muscle_size=float(size),
                  muscle_onset=_value_or_range("muscle onset_s", m.get("onset_s", 0.0), 0.0),
                  muscle_skip=bool(skip))
    if "sensor_bias" in faults:
        b = _sub(faults, "sensor_bias")
        bad = set(b) - {"angle_rad", "pressure_pa"}
        if bad:
            raise ValueError(f"unknown sensor_bias key(s) {sorted(bad)}")
        kw.update(angle_bias=_value_or_range("sensor_bias angle_rad", b.get("angle_rad", 0.0)),
                  pressure_bias=_value_or_range("sensor_bias pressure_pa", b.get("pressure_pa", 0.0)))
    if "supply_droop" in faults:
        droop = _value_or_range("supply_droop", faults["supply_droop"], 1e-3)
        if droop[1] > 1.0:
            raise ValueError(f"faults: supply_droop is a pre-charge factor <= 1, got {faults['supply_droop']!r}")
        kw["supply_droop"] = droop
    if "payload" in faults:
        pl = _sub(faults, "payload")
        bad = set(pl) - {"factor", "time_s"}
        if bad:
            raise ValueError(f"unknown payload key(s) {sorted(bad)}")
        kw.update(payload_factor=_value_or_range("payload factor", pl.get("factor", 1.0), 1e-3),
                  payload_time=_value_or_range("payload time_s", pl.get("time_s", 0.0), 0.0))
    if "valve" in faults:
        v = _sub(faults, "valve")
        bad = set(v) - {"flow_factor", "hysteresis_factor"}
        if bad:
            raise ValueError(f"unknown valve-fault key(s) {sorted(bad)}")
        if "flow_factor" in v:
            kw["flow_factor"] = _value_or_range("valve flow_factor", v["flow_factor"], 1e-3)
        if "hysteresis_factor" in v:
            kw["hysteresis_factor"] = _value_or_range("valve hysteresis_factor", v["hysteresis_factor"], 0.0)
    return FaultConfig(**kw)
