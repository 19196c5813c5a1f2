"""The fast path: the one interface to the compiled integrator loops, by name.

Each loop lives in a module of its own, sharing the ROS2 pieces of
:mod:`.rosenbrock` and the spool pieces of :mod:`.spool`:

* ``"exact_spool"`` (:mod:`.exact_spool`, the ``-v1`` envs' default): exact
  spools, substeps ending at port edges, step control on the arm and the fluid volumes;
* ``"ros2"`` (:mod:`.ros2`, the ``-v0`` envs' solver): every state in one W.

(The spool-as-known-input loop that was tried and not adopted, ``"known_spool"``,
is retired: no result rests on it; docs/model.md section 9 keeps its numbers.)

:class:`FastIntegrator` owns one loop's scratch buffers; :func:`advance_method`
is the compiled dispatch the env kernel calls; :func:`error_scale` gives every
loop its per-state error scales. docs/model.md section 9 has the numbers.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from ..compiled import OPTIONS, compiled
from ..model import layout as L
from ..model.system import work_size
from .exact_spool import advance_exact_spool, exact_spool_tail_size
from .ros2 import advance

__all__ = ["METHODS", "FastIntegrator", "advance", "advance_exact_spool", "advance_method", "error_scale",
           "method_code", "workspace_size"]


def workspace_size(n_units: int, n_spools: int) -> int:
    """Scratch length of every loop: the ROS2 stages and the model's work array, then the exact-spool loop's tail."""
    N = L.state_size(n_units, n_spools)
    return 5 * N + 2 * L.N_QUAD + work_size(n_units) + exact_spool_tail_size(n_spools)


# method="exact_spool" judges its substeps on the arm, the fluid volumes and the power
# unit alone (exact_spool.error_norm_volumes), with scales chosen on the random-action
# episodes of benchmarks/agreement.py's tuning seeds (docs/model.md section 9): the
# power unit (and the spools where they are integrated) at a tenth of the default
# scales, the arm at ten times them (1e-5 rad, 1e-3 rad/s: a tighter arm scale adds
# substeps without improving the episode error), and every muscle's fluid volume at
# 2.5e-6 of the rest volume (a tenth, then a quarter again: the volumes decide the
# episode error; a quarter took the tuning episodes' median / max angle error from
# 0.16 / 0.74 deg to 0.04 / 0.13 deg on the ORV for 1.6x the substeps, and tightening
# the arm, the spools or the power unit instead changed nothing)
EXACT_SPOOL_SCALE_FACTOR = 0.1
EXACT_SPOOL_ARM_FACTOR = 10.0
EXACT_SPOOL_VOLUME_FACTOR = 0.25  # on top of EXACT_SPOOL_SCALE_FACTOR


def error_scale(packed_params: np.ndarray, tolerance: float = 1.0, method: str = "ros2") -> np.ndarray:
    """Absolute tolerance per state for the substep control (times ``tolerance``).

    Each scale is a physically small amount of its quantity: 1e-6 rad of arm
    angle, 0.2 kPa of a taut muscle's pressure, 1e-3 of the stroke, and so on
    (docs/model.md). The vector has one entry more than the state: the scale
    for a slack muscle's fluid volume, 1e-4 of its rest volume (m^3).
    ``method="exact_spool"``: the scales of that loop (``EXACT_SPOOL_*``).
    """
    p = packed_params
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    sl = L.state_slices(n, ns)
    scale = np.empty(L.state_size(n, ns) + 1)
    hanging = int(p[L.P_PLANT]) == L.PLANT_HANGING
    angle_tol = 1e-8 if hanging else 1e-6  # m of load travel, rad of arm angle
    scale[sl["angle"]] = angle_tol
    scale[sl["rate"]] = angle_tol * 100.0
    rest_volume = np.pi * p[L.P_R0] ** 2 * p[L.P_L0]
    scale[sl["fluid_volume"]] = 200.0  # Pa, for taut muscles
    scale[-1] = 1e-4 * rest_volume  # m^3, for slack muscles
    x_max = p[L.P_XMAX]
    # the spool's own error matters through the flows it meters, which the
    # pressure and angle scales already judge; 1e-3 of the stroke is enough
    scale[sl["spool"]] = 1e-3 * x_max
    scale[sl["spool_velocity"]] = 1e-3 * x_max * p[L.P_WV]
    scale[sl["hysteresis"]] = 1e-3
    scale[sl["gas_volume"]] = 1e-4 * p[L.P_VSI]
    scale[sl["pump_speed"]] = 1e-2
    scale[sl["motor_current"]] = 1e-3
    if method == "exact_spool":
        scale *= EXACT_SPOOL_SCALE_FACTOR
        scale[sl["angle"]] = angle_tol * EXACT_SPOOL_ARM_FACTOR
        scale[sl["rate"]] = angle_tol * 100.0 * EXACT_SPOOL_ARM_FACTOR
        for name in ("spool", "spool_velocity", "hysteresis"):
            scale[sl[name]] /= EXACT_SPOOL_SCALE_FACTOR
        scale[-1] *= EXACT_SPOOL_VOLUME_FACTOR
    return scale * tolerance


# the fast path's integrator loops, by name (``FastIntegrator(method=...)``, ``SolverParams.method``)
METHODS = ("ros2", "exact_spool")
DEFAULT_METHOD = "exact_spool"  # SolverParams.method's default (kept equal by a test)
METHOD_ROS2 = 0
METHOD_EXACT_SPOOL = 1
# the loops by method code (numba dispatchers; each compiles on its own when called from Python)
LOOPS = (advance, advance_exact_spool)


def method_code(method: str, packed_params: np.ndarray) -> int:
    """The loop :func:`advance_method` runs for ``method`` on this plant.

    The spool variants need dynamic spools; with a prescribed spool (the
    bench scenario) every method is the plain ROS2 loop.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if int(packed_params[L.P_SPOOL_MODE]) != L.SPOOL_DYNAMIC:
        return METHOD_ROS2
    return METHODS.index(method)


def advance_method(method, y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    """:func:`advance` or :func:`advance_exact_spool` by ``method`` (``METHOD_*``).

    For compiled callers only, with ``method`` a compile-time constant
    (``envs.kernel.KERNELS``): the loop is chosen while the caller is typed, so
    each caller compiles (and caches) just its own loop. From Python, use
    :class:`FastIntegrator` (or a loop of :data:`LOOPS`).
    """
    raise TypeError("advance_method is called from compiled code, with the method a compile-time constant")


# one compiled version per loop, the loop inlined into it (the loops are inline="always"): the env
# kernels' chain has no separate layer for the loop, whose code numba would otherwise optimize and
# emit again in every library that calls it (each library holds a copy of all it calls)
@overload(advance_method, jit_options=dict(OPTIONS))
def _advance_method_overload(method, y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    if not isinstance(method, types.IntegerLiteral) or not 0 <= method.literal_value < len(LOOPS):
        raise TypingError(f"advance_method: the method must be a constant METHOD_* code, got {method}")
    loop = LOOPS[method.literal_value]

    def impl(method, y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
        return loop(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss)

    return impl


def _loop_entry(method: int):
    """A Python-callable compiled :func:`advance_method` for loop ``method``: the env kernels' compiled loop."""

    @compiled(nogil=True)
    def advance_loop(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
        return advance_method(method, y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss)

    return advance_loop


# what FastIntegrator calls, by method code: a thin layer over the loop the env kernels compile (and cache)
ENTRIES = tuple(_loop_entry(code) for code in range(len(METHODS)))


class FastIntegrator:
    """Owns the scratch buffers and step-size memory of the fast path's loop for one system.

    ``substeps`` sets the largest substep, ``control_dt / substeps``;
    ``tolerance`` scales the per-state error scales of :func:`error_scale`;
    ``method`` picks the loop (``METHODS``: "ros2" :func:`advance`,
    "exact_spool" :func:`advance_exact_spool`).
    """

    def __init__(self, packed_params: np.ndarray, substeps: int = 10, tolerance: float = 1.0,
                 method: str = DEFAULT_METHOD) -> None:
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
        self.params = packed_params
        self.substeps = int(substeps)
        self.method = method
        self._method_code = method_code(self.method, packed_params)
        n = int(packed_params[L.P_N_UNITS])
        ns = 1 if int(packed_params[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
        N = L.state_size(n, ns)
        self._ws = np.zeros(workspace_size(n, ns))
        self._jac = np.zeros((N, N))
        self._wrr = np.zeros((n + 5, n + 5))
        # float64 pivots, as in the env's block (envs/buffers.py): the loop called from here is then the same
        # compiled version the env kernels call, not a second compile for int64 pivots
        self._piv = np.zeros(n + 5)
        self._wss = np.zeros((ns, 9))
        self._scale = error_scale(packed_params, tolerance, self.method)
        self._h_first = np.array([np.inf])
        self.substeps_taken = 0

    def reset(self) -> None:
        self._h_first[0] = np.inf
        self.substeps_taken = 0

    def advance(self, y: np.ndarray, quad: np.ndarray, u: np.ndarray, dt: float) -> int:
        status, steps = ENTRIES[self._method_code](
            y, quad, u, dt, dt / self.substeps, self._h_first, self.params, self._scale,
            self._ws, self._jac, self._wrr, self._piv, self._wss,
        )
        self.substeps_taken += steps
        return status
