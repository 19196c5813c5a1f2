"""The study's baseline: model-based feedforward + PI with orderly recruitment (spec section 6).

Each control step the controller

1. inverts the ideal plant along the reference for the required bundle force,
   pressure ``P_req`` and contraction rate;
2. picks the recruitment state ``k`` (units ``1..k-1`` fully open to supply,
   unit ``k`` controlled) from ``P_req`` and the *measured* supply pressure,
   and whether unit ``k+1`` is priming (``P_req >= (k - 1 + k_th) P_s``);
3. inverts the orifice law for the controlled unit's spool opening;
4. inverts the spool dynamics along that target (central differences on the
   known reference) and adds PI on the angle error.

It reads only what a bench controller has: the arm angle, the supply pressure,
the muscle pressures and the known reference; its plant model is a nominal
parameter vector (no model error unless the user passes a different one).

Two laws (``ControllerParams.law``, docs/model.md section 7): ``"study"`` is
the printed law above, unchanged; ``"corrected"`` (the default) adds, from the
moment a recruited unit (state ``k >= 2``) first reads taut until the state
changes, (a) PI gains referred to that unit's port flow gain
(:func:`_referred_gain`) and (b) in the ORV, an orifice inversion through
both paths into the unit, the supply and the cross-flow from the fully open
port below (the spec's cross-flow law, ``min`` rule). Until then (state 1, the
dwell) the two laws are identical.

Priming (not specified by the study, documented in docs/model.md): the primed
unit's port opens ``priming_fill_fraction`` of the stroke, on top of the
bundle-following flow, until its pressure exceeds ``priming_detect_pa``
(it is taut); it then follows the bundle with a proportional hold of its
pressure near ``priming_hold_pa``.
"""

from __future__ import annotations

import math

import numpy as np

from .compiled import compiled
from .model import layout as L
from .model.arm import load_torque
from .model.muscle import active_area
from .params import ControllerParams, SystemParams
from .reference import half_cosine

# controller parameter vector
C_KP = 0
C_KI = 1
C_KTH = 2
C_FILL = 3
C_DETECT = 4
C_HOLD = 5
C_PGAIN = 6
C_ANTI_WINDUP = 7
C_DT = 8
C_REF_INITIAL = 9
C_REF_RISE = 10
C_REF_PERIOD = 11
C_U_MIN = 12
C_U_MAX = 13
C_SKIP_UNIT = 14  # MVS only: 0-based unit taken out of the order (-1: none)
C_SKIP_FROM = 15  # s: from when (the controller is told of the failure then)
C_LAW = 16  # LAW_STUDY or LAW_CORRECTED
C_GAIN_REF_DROP = 17  # Pa: the pressure drop the study's PI gains are referred to
N_CTRL = 18

LAW_STUDY = 0
LAW_CORRECTED = 1
LAWS = {"study": LAW_STUDY, "corrected": LAW_CORRECTED}

# controller state vector
CS_INTEGRAL = 0
CS_PRIMED_TAUT = 1
CS_STATE = 2  # last recruitment state k (1-based)
CS_PRIMING = 3  # last priming flag
CS_RECRUITED_TAUT = 4  # the controlled unit (state >= 2) has read taut since its recruitment
CS_TARGET = 5  # last spool targets (one per spool) ...
N_CTRL_STATE_BASE = 5

_DP_FLOOR = 1.0e3  # Pa, keeps the orifice inversion finite near saturation


@compiled
def required_pressure(t, cp, p):
    """(P_req, Q_req) from the inverse ideal plant along the reference at time t."""
    ref, ref_rate, ref_acc = half_cosine(t, cp[C_REF_INITIAL], cp[C_REF_RISE], cp[C_REF_PERIOD])
    lever = p[L.P_LEVER]
    torque = (
        p[L.P_INERTIA] * ref_acc
        + p[L.P_DAMPING] * ref_rate
        + load_torque(ref, p[L.P_GRAV_AMP], int(p[L.P_PLANT]) == L.PLANT_HANGING)
    )
    x_req = p[L.P_XB0] + lever * ref
    area = active_area(x_req, p[L.P_L0], p[L.P_R0], p[L.P_A], p[L.P_B])
    return torque / lever / area, area * lever * ref_rate


@compiled
def required_opening(t, k, zero_share, supply_p, cp, p, cross_p=-1.0):
    """Spool opening x_v,req of the controlled unit (m), spec 6.3.

    ``zero_share``: the unit's pressure share is 0 (a priming unit).
    ``cross_p`` >= 0: the measured pressure of the ORV port below, fully open
    to the same supply gallery (corrected law): with the ``min`` (or
    ``series``: the same to first order in the opening) cross-flow rule that
    muscle feeds the controlled one through the same opening (spec 3.4), so
    the opening is inverted through both paths. With the study's ``max`` rule
    it feeds it through a full port width as soon as the opening is positive:
    the supply path supplies only what that cross-flow does not, and the
    opening sits at the port edge when the cross-flow alone exceeds the need.
    """
    p_req, q_req = required_pressure(t, cp, p)
    if zero_share:
        share = 0.0
    else:
        share = min(max(p_req - (k - 1) * supply_p, 0.0), supply_p)
    if q_req >= 0.0:
        drop = supply_p - share
    else:
        drop = share
    gain = math.sqrt(max(drop, _DP_FLOOR))
    rule = int(p[L.P_XF_RULE])
    width = p[L.P_XMAX]
    if q_req >= 0.0 and cross_p >= 0.0 and (rule == L.RULE_MIN or rule == L.RULE_SERIES):
        gain += math.sqrt(max(cross_p - share, 0.0))
    if q_req >= 0.0 and cross_p >= 0.0 and rule == L.RULE_MAX:
        q_req = max(q_req - p[L.P_CV] * width * math.sqrt(max(cross_p - share, 0.0)), 0.0)
    x_v = q_req / (p[L.P_CV] * gain)
    return min(max(x_v, -width), width)


@compiled
def spool_voltage(s0, s1, s2, direction, p):
    """Invert the spool dynamics (spec 3.2) for target position, velocity, acceleration.

    ``direction`` (+1 / -1) stands for sgn(x') in the hysteresis term: the
    direction in which the target last moved, jumps included, so that a target
    that stops after rising is still compensated for the hysteresis lag.
    """
    wv = p[L.P_WV]
    x_max = p[L.P_XMAX]
    if int(p[L.P_HYST_MODEL]) == L.HYST_TANH:
        direction = math.tanh(s1 / p[L.P_HYST_VELOCITY])  # the model's own regularized sgn
    pos = s2 / (wv * wv) + 2.0 * p[L.P_DV] * s1 / wv + s0 + p[L.P_FHS] * x_max * direction
    return 100.0 * pos / (p[L.P_KV] * x_max)


@compiled
def _direction(cs, j, target, reversal):
    """Inverse play operator: the direction the target last moved in (+1 / -1).

    The direction flips only after the target has reversed by more than
    ``reversal`` from its last extreme (the Dahl model's reversal travel), so
    that a target that stops after rising is still compensated for the lag,
    and a target that jitters does not toggle the compensation.
    """
    i_t = CS_TARGET + 2 * j
    extreme = cs[i_t]
    direction = cs[i_t + 1]
    if direction >= 0.0:
        if target > extreme:
            extreme = target
        elif target < extreme - reversal:
            direction = -1.0
            extreme = target
    else:
        if target < extreme:
            extreme = target
        elif target > extreme + reversal:
            direction = 1.0
            extreme = target
    cs[i_t] = extreme
    cs[i_t + 1] = direction
    return direction


@compiled
def _priming_offset(primed_pressure, taut, cp, p):
    width = p[L.P_XMAX]
    if taut < 0.5:
        return cp[C_FILL] * width
    off = -cp[C_PGAIN] * (primed_pressure - cp[C_HOLD]) * width
    return min(max(off, -width), cp[C_FILL] * width)


@compiled
def _unit_of(logical, skip):
    """Physical unit of logical unit ``logical`` when unit ``skip`` is out of the order (-1: none)."""
    if skip >= 0 and logical >= skip:
        return logical + 1
    return logical


@compiled
def _share(p_req, k, ps):
    """The controlled unit's nominal pressure share P_req - (k-1) P_s, within [0, P_s]."""
    return min(max(p_req - (k - 1) * ps, 0.0), ps)


@compiled
def _referred_gain(supply_side, ps, share, pk, p_below, cp, p):
    """Factor (<= 1) that refers the study's PI gains to the controlled port's flow gain (corrected law).

    The study's gains (V/rad) were set for state 1, where the controlled port
    sees about 60 kPa on average (reference case). A recruited unit carries a
    small share, so its port sees ``P_s - P_k`` towards supply (in the ORV
    plus the cross-flow path from the fully open port below) or ``P_k``
    towards the reservoir: the same volts pass several times the flow. Above
    the flow gain of a ``C_GAIN_REF_DROP`` drop the gains are scaled by
    ``sqrt(C_GAIN_REF_DROP) / gain``. Of the nominal share and the measured
    pressure, the one giving the larger flow gain is used, so that a
    transient never raises the gains.
    """
    if supply_side:
        low = min(share, pk)
        g = math.sqrt(max(ps - low, _DP_FLOOR))
        rule = int(p[L.P_XF_RULE])
        if p_below >= 0.0 and (rule == L.RULE_MIN or rule == L.RULE_SERIES):
            g += math.sqrt(max(p_below - low, 0.0))
    else:
        g = math.sqrt(max(max(share, pk), _DP_FLOOR))
    return min(1.0, math.sqrt(cp[C_GAIN_REF_DROP]) / g)


@compiled
def baseline_command(t, angle, supply_p, muscle_p, cp, p, cs, u):
    """Valve commands (V) into ``u``; updates controller state ``cs``.

    Returns (recruitment state k, 1 if a unit is priming else 0).
    """
    n = int(p[L.P_N_UNITS])
    orv = int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV
    corrected = int(cp[C_LAW]) == LAW_CORRECTED
    dt = cp[C_DT]
    width = p[L.P_XMAX]
    ps = max(supply_p, _DP_FLOOR)
    tol = p[L.P_HYST_TRAVEL]
    volts_per_m = 100.0 / (p[L.P_KV] * width)

    # MVS skipping a failed unit: logical unit l drives physical unit unit_of(l)
    skip = -1
    if not orv and cp[C_SKIP_UNIT] >= 0.0 and t >= cp[C_SKIP_FROM]:
        skip = int(cp[C_SKIP_UNIT])
    n_order = n - 1 if skip >= 0 else n

    p_req, _ = required_pressure(t, cp, p)
    k = 1
    while k < n_order and p_req >= k * ps:
        k += 1
    kth = cp[C_KTH]
    priming = k < n_order and kth < 1.0 and p_req >= (k - 1 + kth) * ps
    if k != int(cs[CS_STATE]):
        cs[CS_RECRUITED_TAUT] = 0.0
    if k != int(cs[CS_STATE]) or (1.0 if priming else 0.0) != cs[CS_PRIMING]:
        cs[CS_PRIMED_TAUT] = 0.0
    cs[CS_STATE] = k
    cs[CS_PRIMING] = 1.0 if priming else 0.0
    if priming and muscle_p[_unit_of(k, skip)] >= cp[C_DETECT]:
        cs[CS_PRIMED_TAUT] = 1.0
    # corrected law: the recruited (controlled) unit has turned taut since its recruitment
    controlled_unit = _unit_of(k - 1, skip)
    if k >= 2 and muscle_p[controlled_unit] >= cp[C_DETECT]:
        cs[CS_RECRUITED_TAUT] = 1.0
    recruited_taut = corrected and k >= 2 and cs[CS_RECRUITED_TAUT] > 0.5
    # ORV, corrected law, once the recruited unit is taut: the pressure of the
    # fully open port below, which feeds it through the same opening. Before
    # that (the dwell) the study's law is kept, so the dwell is the study's.
    p_below = -1.0
    if recruited_taut and orv and not priming:
        p_below = muscle_p[k - 2]

    ref, _, _ = half_cosine(t, cp[C_REF_INITIAL], cp[C_REF_RISE], cp[C_REF_PERIOD])
    error = ref - angle
    integral_next = cs[CS_INTEGRAL] + error * dt
    feedback = cp[C_KP] * error + cp[C_KI] * integral_next

    if orv:
        # ORV: one spool; priming unit k+1 needs the spool past port k
        port = k if priming else k - 1  # 0-based port under control
        base = 2.0 * port * width
        xm = required_opening(t - dt, k, priming, ps, cp, p, p_below)
        x0 = required_opening(t, k, priming, ps, cp, p, p_below)
        xp = required_opening(t + dt, k, priming, ps, cp, p, p_below)
        offset = _priming_offset(muscle_p[k], cs[CS_PRIMED_TAUT], cp, p) if priming else 0.0
        s0 = base + x0 + offset
        s1 = (xp - xm) / (2.0 * dt)
        s2 = (xp - 2.0 * x0 + xm) / (dt * dt)
        direction = _direction(cs, 0, s0, tol)
        u_ff = spool_voltage(s0, s1, s2, direction, p)
        if recruited_taut and not priming:
            share = _share(p_req, k, ps)
            feedback *= _referred_gain(x0 + feedback / volts_per_m >= 0.0, ps, share, muscle_p[k - 1], p_below, cp, p)
        u_raw = u_ff + feedback
        lo, hi = cp[C_U_MIN], cp[C_U_MAX]
        u[0] = min(max(u_raw, lo), hi)
        controlled_raw = u_raw
    else:
        lo, hi = -10.0, 10.0
        controlled = controlled_unit
        primed = _unit_of(k, skip) if priming else -1
        for logical in range(n_order):
            j = _unit_of(logical, skip)
            u[j] = hi if logical < k - 1 else lo
            if j != controlled and j != primed:
                _direction(cs, j, width if logical < k - 1 else -width, tol)
        if skip >= 0:
            u[skip] = lo  # the failed unit's valve vents
            _direction(cs, skip, -width, tol)
        xm = required_opening(t - dt, k, False, ps, cp, p)
        x0 = required_opening(t, k, False, ps, cp, p)
        xp = required_opening(t + dt, k, False, ps, cp, p)
        direction = _direction(cs, controlled, x0, tol)
        s1 = (xp - xm) / (2.0 * dt)
        s2 = (xp - 2.0 * x0 + xm) / (dt * dt)
        u_raw = spool_voltage(x0, s1, s2, direction, p)
        if recruited_taut:
            share = _share(p_req, k, ps)
            feedback *= _referred_gain(x0 + feedback / volts_per_m >= 0.0, ps, share, muscle_p[controlled], -1.0, cp, p)
        u_raw += feedback
        u[controlled] = min(max(u_raw, lo), hi)
        controlled_raw = u_raw
        if priming:
            xm = required_opening(t - dt, k + 1, True, ps, cp, p)
            x0 = required_opening(t, k + 1, True, ps, cp, p)
            xp = required_opening(t + dt, k + 1, True, ps, cp, p)
            offset = _priming_offset(muscle_p[primed], cs[CS_PRIMED_TAUT], cp, p)
            direction = _direction(cs, primed, x0 + offset, tol)
            u_prime = spool_voltage(
                x0 + offset, (xp - xm) / (2.0 * dt), (xp - 2.0 * x0 + xm) / (dt * dt), direction, p
            )
            u[primed] = min(max(u_prime, lo), hi)

    # conditional integration: no integration while saturated in the error's direction
    windup = (controlled_raw > hi and error > 0.0) or (controlled_raw < lo and error < 0.0)
    if not (cp[C_ANTI_WINDUP] > 0.5 and windup):
        cs[CS_INTEGRAL] = integral_next
    return k, 1 if priming else 0


def pack_controller(
    params: SystemParams,
    controller: ControllerParams,
    control_dt_s: float,
    initial_angle_rad: float,
    rise_rad: float,
    period_s: float,
) -> np.ndarray:
    controller.validate()
    cp = np.zeros(N_CTRL)
    cp[C_KP] = controller.kp_v_per_rad
    cp[C_KI] = controller.ki_v_per_rad_s
    cp[C_KTH] = controller.kth
    cp[C_FILL] = controller.priming_fill_fraction
    cp[C_DETECT] = controller.priming_detect_pa
    cp[C_HOLD] = controller.priming_hold_pa
    cp[C_PGAIN] = controller.priming_gain_per_pa
    cp[C_ANTI_WINDUP] = 1.0 if controller.anti_windup else 0.0
    cp[C_DT] = control_dt_s
    cp[C_REF_INITIAL] = initial_angle_rad
    cp[C_REF_RISE] = rise_rad
    cp[C_REF_PERIOD] = period_s
    lo, hi = L.input_limits(params)
    cp[C_U_MIN] = lo
    cp[C_U_MAX] = hi
    cp[C_SKIP_UNIT] = -1.0
    cp[C_SKIP_FROM] = np.inf
    cp[C_LAW] = LAWS[controller.law]
    cp[C_GAIN_REF_DROP] = controller.gain_reference_drop_pa
    return cp


class BaselineController:
    """Feedforward + PI with orderly recruitment, for the ORV or the MVS, any n >= 2.

    ``model`` is the plant model the controller assumes (the nominal
    parameters); it never sees the simulated plant's state.
    """

    def __init__(
        self,
        model: SystemParams,
        controller: ControllerParams,
        control_dt_s: float,
        initial_angle_rad: float,
        rise_rad: float,
        period_s: float,
    ) -> None:
        if model.arm.plant != "arm":
            raise ValueError("the baseline controller drives the arm plant, not the bench's hanging load")
        self.model = model
        self.settings = controller
        self.n_spools = model.n_spools
        self._p = L.pack_params(model)
        self._cp = pack_controller(model, controller, control_dt_s, initial_angle_rad, rise_rad, period_s)
        self._cs = np.zeros(N_CTRL_STATE_BASE + 2 * self.n_spools)
        self.reset()

    def reset(self) -> None:
        """Forget the integrator and the recruitment memory (a new episode)."""
        self._cs[:] = 0.0
        self._cs[CS_STATE] = 1.0
        # spool targets start where initial_state puts the spools, at rest:
        # the controlled spool with no hysteresis history (direction 0 acts as
        # rising, matching the Dahl state h = 0), MVS upper valves vented
        w = self.model.valve.rated_stroke_m
        for j in range(self.n_spools):
            if self.model.valve_type == "mvs" and j > 0:
                self._cs[CS_TARGET + 2 * j] = -w
                self._cs[CS_TARGET + 2 * j + 1] = -1.0

    @property
    def integral(self) -> float:
        return float(self._cs[CS_INTEGRAL])

    @property
    def packed_settings(self) -> np.ndarray:
        """The packed settings vector (``C_*`` indices) the compiled :func:`baseline_command` reads.

        The live array, not a copy: the compiled environment step reads it in
        place, and the setters above write into it.
        """
        return self._cp

    @property
    def state(self) -> np.ndarray:
        """The controller's memory (``CS_*`` indices: PI integral, recruitment, priming, spool targets).

        The live array, not a copy: :func:`baseline_command` updates it in place.
        """
        return self._cs

    @property
    def state_size(self) -> int:
        return int(self._cs.shape[0])

    def set_reference(self, initial_angle_rad: float, rise_rad: float, period_s: float) -> None:
        self._cp[C_REF_INITIAL] = initial_angle_rad
        self._cp[C_REF_RISE] = rise_rad
        self._cp[C_REF_PERIOD] = period_s

    def skip_unit(self, unit: int | None, from_s: float = 0.0) -> None:
        """MVS only: take a failed unit (0-based) out of the recruitment order from ``from_s`` on."""
        if unit is None:
            self._cp[C_SKIP_UNIT] = -1.0
            self._cp[C_SKIP_FROM] = np.inf
            return
        if self.model.valve_type != "mvs":
            raise ValueError("only the MVS can skip a unit: the ORV's ports recruit in a fixed order")
        if not (isinstance(unit, (int, np.integer)) and 0 <= unit < self.model.n_units):
            raise ValueError(f"unit must be in 0..{self.model.n_units - 1}, got {unit!r}")
        if self.model.n_units < 2:
            raise ValueError("skipping needs at least two units")
        self._cp[C_SKIP_UNIT] = float(unit)
        self._cp[C_SKIP_FROM] = float(from_s)

    def set_kth(self, kth: float) -> None:
        if not (math.isfinite(kth) and 0.0 < kth <= 1.0):
            raise ValueError(f"kth must be in (0, 1], got {kth!r}")
        self._cp[C_KTH] = kth

    def command(
        self, t: float, angle: float, supply_pressure: float, muscle_pressures: np.ndarray, out: np.ndarray
    ) -> tuple[int, int]:
        """Valve commands in volts into ``out``; returns (recruitment state, priming flag)."""
        return baseline_command(t, angle, supply_pressure, muscle_pressures, self._cp, self._p, self._cs, out)
