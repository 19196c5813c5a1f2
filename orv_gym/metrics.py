"""The study's metrics (spec section 7), computed from sampled trajectories.

All metrics are functions of control-instant samples, so the fast path, the
reference path and any policy's roll-out through the environments are scored
by the same code. Integrals over time use the trapezoidal rule on the control
grid (1 ms by default).
"""

from __future__ import annotations

import math

import numpy as np

DIP_WINDOW_S = 0.15
TAUT_PRESSURE_PA = 1.0e3  # a muscle above this pressure has de-slacked (the dwell ends)
#: Tracking has failed when the arm lags the reference by more than this fraction of the rise at some
#: instant: it is less than halfway to where it should be (docs/model.md section 8). The study says
#: tracking fails at Q_N = 4 l/min; this names what that means in our numbers.
TRACKING_FAILURE_LAG_FRACTION = 0.5


def _window(time: np.ndarray, t_end: float) -> np.ndarray:
    return time <= t_end + 1e-12


def iae(time: np.ndarray, reference: np.ndarray, angle: np.ndarray, t_end: float) -> float:
    """Integral of ``|theta_ref - theta|`` over [0, t_end] (rad s)."""
    mask = _window(time, t_end)
    err = np.abs(reference[mask] - angle[mask])
    return float(np.trapezoid(err, time[mask]))


def efficiency(work_j: float, energy_in_j: float) -> float:
    """eta = W_bundle / E_in (spec section 7); NaN if no energy was delivered."""
    if not energy_in_j > 0.0:
        return math.nan
    return float(work_j / energy_in_j)


def recruitment_events(time: np.ndarray, recruitment: np.ndarray) -> list[int]:
    """Sample indices at which the recruitment state increases."""
    rec = np.asarray(recruitment)
    return [int(i) for i in np.nonzero(rec[1:] > rec[:-1])[0] + 1]


def recruitment_angles_deg(time, angle, recruitment, t_end: float) -> list[float]:
    return [
        math.degrees(float(angle[i])) for i in recruitment_events(time, recruitment) if time[i] <= t_end + 1e-12
    ]


def dip_deg(time, reference, angle, recruitment, t_end: float) -> float | None:
    """Largest theta_ref - theta (deg) in the 0.15 s after any recruitment; None if none happened."""
    events = [i for i in recruitment_events(time, recruitment) if time[i] <= t_end + 1e-12]
    if not events:
        return None
    worst = -math.inf
    for i in events:
        mask = (time >= time[i] - 1e-12) & (time <= time[i] + DIP_WINDOW_S + 1e-12)
        worst = max(worst, float(np.max(reference[mask] - angle[mask])))
    return math.degrees(worst)


def tracking_failed(max_lag_rad: float, rise_rad: float) -> bool:
    """Whether a roll-out's largest lag exceeds :data:`TRACKING_FAILURE_LAG_FRACTION` of its rise."""
    return bool(max_lag_rad > TRACKING_FAILURE_LAG_FRACTION * abs(rise_rad))


def tracking_metrics(time, reference, angle, recruitment, work_j, energy_in_j, t_end: float) -> dict:
    """The study's metrics for one roll-out, as plain Python numbers.

    ``max_lag_deg`` is the largest ``theta_ref - theta`` (the arm behind the reference); the rise is the
    reference's largest excursion from its start over the window.
    """
    mask = _window(time, t_end)
    err = reference[mask] - angle[mask]
    lag = float(np.max(err))
    rise = float(np.max(np.abs(reference[mask] - reference[0])))
    return {
        "max_lag_deg": math.degrees(lag),
        "tracking_failed": tracking_failed(lag, rise),
        "iae": iae(time, reference, angle, t_end),
        "efficiency": efficiency(work_j, energy_in_j),
        "recruit_angles_deg": recruitment_angles_deg(time, angle, recruitment, t_end),
        "dip_deg": dip_deg(time, reference, angle, recruitment, t_end),
        "max_abs_error_deg": math.degrees(float(np.max(np.abs(err)))),
        "final_error_deg": math.degrees(float(err[-1])),
        "work_j": float(work_j),
        "energy_in_j": float(energy_in_j),
    }


# --------------------------------------------------------------------------
# Recruitment fidelity: what happens to the recruited muscle and the arm after recruitment

def _first_recruitment(time, recruitment, t_end: float) -> int | None:
    events = [i for i in recruitment_events(time, recruitment) if time[i] <= t_end + 1e-12]
    return events[0] if events else None


def reslack_count(time, recruitment, pressures, t_end: float) -> int | None:
    """How often the first recruited muscle goes slack again after it first turned taut, up to ``t_end``.

    The recruited muscle is unit ``k`` of recruitment state ``k`` (units in
    order). Counted: taut-to-slack transitions of its pressure reading
    (``TAUT_PRESSURE_PA``) while the reference rises. None if nothing was recruited.
    """
    i = _first_recruitment(time, recruitment, t_end)
    if i is None:
        return None
    unit = int(recruitment[i]) - 1
    if unit >= pressures.shape[1]:
        return None
    mask = (time >= time[i] - 1e-12) & (time <= t_end + 1e-12)
    taut = pressures[mask, unit] > TAUT_PRESSURE_PA
    first = np.nonzero(taut)[0]
    if first.size == 0:
        return 0
    after = taut[first[0]:]
    return int(np.count_nonzero(after[:-1] & ~after[1:]))


def late_error_deg(time, reference, angle, recruitment, t_end: float) -> float | None:
    """Largest ``|theta_ref - theta|`` (deg) from ``DIP_WINDOW_S`` after the first recruitment to ``t_end``.

    The error the recruitment leaves behind once its dip window is over; None
    if nothing was recruited or the window is empty.
    """
    i = _first_recruitment(time, recruitment, t_end)
    if i is None:
        return None
    mask = (time >= time[i] + DIP_WINDOW_S - 1e-12) & (time <= t_end + 1e-12)
    if not mask.any():
        return None
    return math.degrees(float(np.max(np.abs(reference[mask] - angle[mask]))))


def dwell_s(time: np.ndarray, recruitment: np.ndarray, pressures: np.ndarray) -> float | None:
    """Time from the first recruitment until the newly recruited muscle is taut (> 1 kPa); 0 if it already was.

    None if nothing was recruited, or the recruited muscle never turned taut.
    """
    events = recruitment_events(time, recruitment)
    if not events:
        return None
    i = events[0]
    unit = int(recruitment[i]) - 1
    if unit >= pressures.shape[1]:
        return None
    taut = np.nonzero(pressures[i:, unit] > TAUT_PRESSURE_PA)[0]
    return None if taut.size == 0 else float(time[i + taut[0]] - time[i])


def recruitment_metrics(time, reference, angle, recruitment, pressures, t_end: float) -> dict:
    """Re-slack count, late error and dwell of one roll-out (None where nothing was recruited)."""
    return {
        "reslack_count": reslack_count(time, recruitment, pressures, t_end),
        "late_error_deg": late_error_deg(time, reference, angle, recruitment, t_end),
        "dwell_s": dwell_s(time, recruitment, pressures),
    }
