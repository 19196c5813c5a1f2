"""Figures a reader of the study wants: tracking, pressures, spool, recruitment."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .simulation import RunResult  # noqa: E402


def _save(fig, path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)  # no half-written figure under the user's name


def plot_arm(result: RunResult, path: str | Path, title: str = "", rated_stroke_m: float | None = None) -> None:
    tr = result.trajectory
    t = tr.time
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ax = axes[0]
    ax.plot(t, np.degrees(tr.reference), "k--", label="reference")
    ax.plot(t, np.degrees(tr.angle), "C0", label="arm")
    ax.set_ylabel("angle (deg)")
    ax.legend(loc="lower right")
    ax.set_title(title or f"{result.valve.upper()} ({result.solver} solver): IAE {result.metrics['iae']:.4g} rad s")
    ax = axes[1]
    ax.plot(t, tr.supply_pressure / 1e3, "k", label="supply")
    for i in range(tr.muscle_pressures.shape[1]):
        ax.plot(t, tr.muscle_pressures[:, i] / 1e3, label=f"muscle {i + 1}")
    ax.set_ylabel("pressure (kPa)")
    ax.legend(loc="lower right")
    ax = axes[2]
    scale = 1e3
    for j in range(tr.spool.shape[1]):
        ax.plot(t, tr.spool[:, j] * scale, label=f"spool {j + 1}" if tr.spool.shape[1] > 1 else "spool")
    if rated_stroke_m is not None and result.valve == "orv":
        n = tr.muscle_pressures.shape[1]
        for k in range(n):
            ax.axhline(2 * k * rated_stroke_m * scale, color="0.7", lw=0.8, ls=":")
    ax.set_ylabel("spool (mm)")
    ax.legend(loc="lower right")
    ax = axes[3]
    ax.step(t, tr.recruitment, where="post", label="recruitment state k")
    if np.any(tr.priming):
        ax.step(t, tr.recruitment + 0.5 * tr.priming, where="post", ls="--", label="k + 0.5 priming")
    ax.set_ylabel("state")
    ax.set_xlabel("time (s)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    _save(fig, path)


def plot_bench(result: RunResult, path: str | Path) -> None:
    tr = result.trajectory
    t = tr.time
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax = axes[0]
    ax.plot(t, tr.supply_pressure / 1e3, "k", label="source")
    for i in range(tr.muscle_pressures.shape[1]):
        ax.plot(t, tr.muscle_pressures[:, i] / 1e3, label=f"muscle {i + 1}")
    ax.set_ylabel("pressure (kPa)")
    ax.legend(loc="lower right")
    ax.set_title(f"Bench validation: constant-speed ORV spool ({result.solver} solver)")
    axes[1].plot(t, tr.spool[:, 0] * 1e3)
    axes[1].set_ylabel("spool (mm)")
    axes[2].plot(t, tr.angle * 1e3)
    axes[2].set_ylabel("load lift (mm)")
    axes[2].set_xlabel("time (s)")
    fig.tight_layout()
    _save(fig, path)
