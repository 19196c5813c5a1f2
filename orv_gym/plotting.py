"""Figures: one simulation (tracking, pressures, spool, recruitment; the bench) and the evaluation's plots.

:func:`plot_arm` / :func:`plot_bench` draw a :class:`~orv_gym.simulation.RunResult`;
the ``plot_*`` functions below them draw evaluation rows and trajectories
(:mod:`orv_gym.evaluation`), :func:`write_plots` the set ``evaluate --plots``
writes. Figures are built with :class:`matplotlib.figure.Figure` and written
to files (atomically, :func:`orv_gym.atomic_files.save_figure`), never shown:
no pyplot state and no global backend selection, so importing this module
changes nothing for an interactive session.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import VALVES
from .atomic_files import save_figure
from .result_rows import is_reference_row, mean_of, policy_valve_pairs, select_rows

if TYPE_CHECKING:
    from .simulation import RunResult


def _figure(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], **kwargs: Any):
    """(figure, axes) of a figure that is only ever written to a file (Agg canvas, no window)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)


# ---------------------------------------------------------------------------
# one simulation


def _pressure_panel(ax, tr, supply_label: str) -> None:
    """Supply and muscle pressures (kPa) of a trajectory."""
    ax.plot(tr.time, tr.supply_pressure / 1e3, "k", label=supply_label)
    for i in range(tr.muscle_pressures.shape[1]):
        ax.plot(tr.time, tr.muscle_pressures[:, i] / 1e3, label=f"muscle {i + 1}")
    ax.set_ylabel("pressure (kPa)")
    ax.legend(loc="lower right")


def plot_arm(result: RunResult, path: str | Path, title: str = "", rated_stroke_m: float | None = None) -> None:
    tr = result.trajectory
    t = tr.time
    fig, axes = _figure(4, 1, figsize=(8, 10), sharex=True)
    ax = axes[0]
    ax.plot(t, np.degrees(tr.reference), "k--", label="reference")
    ax.plot(t, np.degrees(tr.angle), "C0", label="arm")
    ax.set_ylabel("angle (deg)")
    ax.legend(loc="lower right")
    ax.set_title(title or f"{result.valve.upper()} ({result.solver} solver): IAE {result.metrics['iae']:.4g} rad s")
    _pressure_panel(axes[1], tr, "supply")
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
    save_figure(fig, path, dpi=120)


def plot_bench(result: RunResult, path: str | Path) -> None:
    tr = result.trajectory
    t = tr.time
    fig, axes = _figure(3, 1, figsize=(8, 8), sharex=True)
    ax = axes[0]
    _pressure_panel(ax, tr, "source")
    ax.set_title(f"Bench validation: constant-speed ORV spool ({result.solver} solver)")
    axes[1].plot(t, tr.spool[:, 0] * 1e3)
    axes[1].set_ylabel("spool (mm)")
    axes[2].plot(t, tr.angle * 1e3)
    axes[2].set_ylabel("load lift (mm)")
    axes[2].set_xlabel("time (s)")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)


# ---------------------------------------------------------------------------
# evaluation rows and trajectories


def plot_trajectories(trajectories: Sequence[dict], path: str | Path, title: str) -> None:
    fig, axes = _figure(5, 1, figsize=(8, 12.5), sharex=True)
    drawn_ref = False
    for i, tr in enumerate(trajectories):
        lab = f"{tr['policy']} {tr['valve'].upper()}"
        if tr.get("experiment") == "qn_sweep":
            lab += f" Q_N {tr['qn_lpm']:g} l/min"
        if not drawn_ref:
            axes[0].plot(tr["time"], np.degrees(tr["reference"]), "k--", lw=1.2, label="reference")
            drawn_ref = True
        axes[0].plot(tr["time"], np.degrees(tr["angle"]), color=f"C{i % 10}", lw=1.1, label=lab)
        axes[1].plot(tr["time"], np.degrees(tr["reference"] - tr["angle"]), color=f"C{i % 10}", lw=1.1)
        axes[2].step(tr["time"], tr["recruitment"] + 0.03 * i, where="post", color=f"C{i % 10}", lw=1.1)
        pressures = np.asarray(tr["muscle_pressures"])
        if pressures.ndim == 2 and pressures.shape[1] > 1:
            axes[3].plot(tr["time"], pressures[:, 1] / 1e3, color=f"C{i % 10}", lw=1.1)
        command = np.asarray(tr.get("valve_command", ()))
        if command.ndim == 2:
            for j in range(command.shape[1]):  # MVS: valve 1 solid, valve 2 dashed, ...
                axes[4].step(tr["time"], command[:, j], where="pre", color=f"C{i % 10}", lw=1.0,
                             ls=("-", "--", ":", "-.")[j % 4])
    axes[0].set_ylabel("angle (deg)")
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_title(title)
    axes[1].set_ylabel("error ref - angle (deg)")
    axes[1].axhline(0, color="0.6", lw=0.8)
    axes[2].set_ylabel("recruitment state")
    axes[3].set_ylabel("muscle 2 pressure (kPa)")
    axes[4].set_ylabel("valve command (V)\n(MVS: valve 2 dashed)")
    axes[4].set_xlabel("time (s)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def plot_iae_heatmaps(rows: Sequence[dict], path: str | Path) -> bool:
    pairs = policy_valve_pairs(rows)
    rises = sorted({r["dtheta_deg"] for r in rows})
    masses = sorted({r["mass_kg"] for r in rows})
    if len(rises) * len(masses) < 2:
        return False
    cols = min(len(pairs), 3)
    nrows = math.ceil(len(pairs) / cols)
    fig, axes = _figure(nrows, cols, figsize=(4.2 * cols, 3.6 * nrows), squeeze=False)
    for ax in axes.flat[len(pairs):]:
        ax.set_visible(False)
    for ax, (p, v) in zip(axes.flat, pairs, strict=False):
        grid = np.full((len(rises), len(masses)), np.nan)
        for r in rows:
            if r["policy"] == p and r["valve"] == v:
                grid[rises.index(r["dtheta_deg"]), masses.index(r["mass_kg"])] = r["iae"]
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses], fontsize=7)
        ax.set_yticks(range(len(rises)), [f"{d:g}" for d in rises], fontsize=7)
        ax.set_xlabel("tip mass (kg)")
        ax.set_ylabel("rise (deg)")
        ax.set_title(f"IAE (rad s): {p} {v.upper()}", fontsize=9)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    return True


def plot_vs_kth(rows: Sequence[dict], path: str | Path) -> bool:
    base = [r for r in rows if r["kind"] == "baseline" and r.get("controller", "corrected") == "corrected"]
    kths = sorted({r["kth"] for r in base})
    if len(kths) < 2:
        return False
    fig, axes = _figure(1, 2, figsize=(10, 4))
    for i, v in enumerate(v for v in VALVES if any(r["valve"] == v for r in base)):
        mean_iae = [mean_of(r["iae"] for r in base if r["valve"] == v and r["kth"] == k) for k in kths]
        mean_eff = [mean_of(r["efficiency"] for r in base if r["valve"] == v and r["kth"] == k) for k in kths]
        axes[0].plot(kths, mean_iae, "o-", color=f"C{i}", label=f"{v.upper()} mean over grid")
        axes[1].plot(kths, [np.nan if e is None else e for e in mean_eff], "o-", color=f"C{i}",
                     label=f"{v.upper()} mean over grid")
        ref = [next((r for r in base if r["valve"] == v and r["kth"] == k
                     and is_reference_row(r)), None) for k in kths]
        refs = [r for r in ref if r is not None]
        if len(refs) == len(ref) and len({(r["dtheta_deg"], r["mass_kg"]) for r in base}) > 1:
            axes[0].plot(kths, [r["iae"] for r in refs], "s--", color=f"C{i}", label=f"{v.upper()} reference case")
            axes[1].plot(kths, [np.nan if r["efficiency"] is None else r["efficiency"] for r in refs], "s--",
                         color=f"C{i}", label=f"{v.upper()} reference case")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("k_th")
    axes[0].set_ylabel("IAE (rad s)")
    axes[1].set_xlabel("k_th")
    axes[1].set_ylabel("efficiency")
    for ax in axes:
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("Baseline: IAE and efficiency against the priming threshold k_th")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    return True


def plot_efficiency_vs_iae(rows: Sequence[dict], path: str | Path) -> None:
    fig, ax = _figure(figsize=(7, 5))
    for i, (p, v) in enumerate(policy_valve_pairs(rows)):
        sel = [r for r in rows if r["policy"] == p and r["valve"] == v and r["efficiency"] is not None]
        if not sel:
            continue
        x = [r["iae"] for r in sel]
        y = [r["efficiency"] for r in sel]
        ax.scatter(x, y, s=12, alpha=0.45, color=f"C{i % 10}")
        ax.scatter([np.mean(x)], [np.mean(y)], s=90, marker="*", color=f"C{i % 10}", edgecolor="k",
                   label=f"{p} {v.upper()} (star: mean)")
    ax.set_xscale("log")
    ax.set_xlabel("IAE (rad s)")
    ax.set_ylabel("efficiency")
    ax.set_title("Efficiency against IAE (dots: conditions)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def write_plots(rows: Sequence[dict], trajectories: Sequence[dict], folder: str | Path,
                prefix: str = "") -> list[Path]:
    folder = Path(folder)
    written = []
    if trajectories:
        c = trajectories[0]["condition"]
        what = "reference case" if c.is_reference else "condition"
        p = folder / f"{prefix}trajectories.png"
        plot_trajectories(trajectories, p, f"{what}: {c.label()} in {c.period_s:g} s")
        written.append(p)
    p = folder / f"{prefix}iae_heatmaps.png"
    if plot_iae_heatmaps(rows, p):
        written.append(p)
    p = folder / f"{prefix}iae_efficiency_vs_kth.png"
    if plot_vs_kth(rows, p):
        written.append(p)
    p = folder / f"{prefix}efficiency_vs_iae.png"
    plot_efficiency_vs_iae(rows, p)
    written.append(p)
    return written


def plot_efficiency_maps(rows: Sequence[dict], path: str | Path) -> bool:
    """ORV and MVS efficiency over the grid and their difference (k_th = 1 baselines)."""
    rises = sorted({r["dtheta_deg"] for r in rows})
    masses = sorted({r["mass_kg"] for r in rows})
    if len(rises) * len(masses) < 2:
        return False
    grids = {}
    for v in VALVES:
        g = np.full((len(rises), len(masses)), np.nan)
        for r in select_rows(rows, valve=v):
            if r["efficiency"] is not None:
                g[rises.index(r["dtheta_deg"]), masses.index(r["mass_kg"])] = r["efficiency"]
        grids[v] = g
    fig, axes = _figure(1, 3, figsize=(13, 3.8))
    for ax, (title, g, cmap) in zip(axes, (("ORV efficiency", grids["orv"], "viridis"),
                                           ("MVS efficiency", grids["mvs"], "viridis"),
                                           ("ORV - MVS", grids["orv"] - grids["mvs"], "coolwarm"))):
        lim = np.nanmax(np.abs(g)) if cmap == "coolwarm" and np.isfinite(g).any() else None
        im = ax.imshow(g, origin="lower", aspect="auto", cmap=cmap,
                       vmin=-lim if lim else None, vmax=lim if lim else None)
        ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses], fontsize=7)
        ax.set_yticks(range(len(rises)), [f"{d:g}" for d in rises], fontsize=7)
        ax.set_xlabel("tip mass (kg)")
        ax.set_ylabel("rise (deg)")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    return True


def plot_qn_sweep(trajectories: Sequence[dict], path: str | Path) -> None:
    valves = [v for v in VALVES if any(t["valve"] == v for t in trajectories)]
    fig, axes = _figure(2, len(valves), figsize=(6 * len(valves), 7), squeeze=False, sharex=True)
    for j, v in enumerate(valves):
        sel = sorted((t for t in trajectories if t["valve"] == v), key=lambda t: t["qn_lpm"])
        for i, t in enumerate(sel):
            if i == 0:
                axes[0, j].plot(t["time"], np.degrees(t["reference"]), "k--", lw=1.2, label="reference")
            axes[0, j].plot(t["time"], np.degrees(t["angle"]), color=f"C{i}", lw=1.1,
                            label=f"Q_N {t['qn_lpm']:g} l/min")
            if t["muscle_pressures"].shape[1] > 1:
                axes[1, j].plot(t["time"], t["muscle_pressures"][:, 1] / 1e3, color=f"C{i}", lw=1.1)
        axes[0, j].set_title(f"{v.upper()}: reference case, Q_N sweep (k_th = 1)", fontsize=9)
        axes[0, j].set_ylabel("angle (deg)")
        axes[0, j].legend(fontsize=7, loc="lower right")
        axes[1, j].set_ylabel("muscle 2 pressure (kPa)")
        axes[1, j].set_xlabel("time (s)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def plot_learning_curves(curves: dict[str, list[tuple[np.ndarray, np.ndarray]]], path: str | Path,
                         title: str = "Learning curves: validation IAE") -> bool:
    """Mean validation IAE against env steps: per group the mean over its seeds and a 95 % bootstrap band.

    ``curves``: group label -> one (timesteps, mean IAE per evaluation) pair per seed, as
    :func:`orv_gym.training.read_tracking` returns them. Seeds are cut to their common evaluations.
    """
    drawn = False
    fig, ax = _figure(figsize=(8, 4.8))
    for i, (label, seeds) in enumerate(curves.items()):
        seeds = [(np.asarray(t), np.asarray(y)) for t, y in seeds if len(t)]
        if not seeds:
            continue
        n = min(len(t) for t, _ in seeds)
        steps = seeds[0][0][:n]
        ys = np.array([y[:n] for _, y in seeds])  # (seeds, evaluations)
        mean = ys.mean(axis=0)
        band = np.array([_mean_ci(ys[:, j]) for j in range(n)])
        ax.plot(steps, mean, color=f"C{i % 10}", lw=1.4, label=f"{label} ({len(seeds)} seeds)")
        if len(seeds) > 1:
            ax.fill_between(steps, band[:, 0], band[:, 1], color=f"C{i % 10}", alpha=0.2, lw=0)
        drawn = True
    if not drawn:
        return False
    ax.set_yscale("log")
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean IAE on the validation conditions (rad s)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    return True


def _mean_ci(values: np.ndarray) -> tuple[float, float]:
    """95 % bootstrap CI of the mean of ``values`` over seeds (2000 replicates, percentile, fixed seed)."""
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return float(v.mean()), float(v.mean())
    rng = np.random.default_rng(0)
    means = v[rng.integers(0, v.size, size=(2000, v.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def plot_kth_search(trials: Sequence[dict], path: str | Path, title: str) -> bool:
    """A baseline k_th search's complete trials: mean validation IAE and efficiency against k_th, best marked."""
    done = sorted((t["params"]["kth"], t["iae"], t["efficiency"]) for t in trials
                  if t.get("complete") and t.get("iae") is not None and "kth" in t.get("params", {}))
    if not done:
        return False
    kth, iae, eff = (np.array(v, dtype=float) for v in zip(*done))
    best = int(np.argmin(iae))
    fig, ax = _figure(figsize=(7, 4.2))
    ax.semilogy(kth, iae, "o-", color="C0", ms=3.5, lw=1.0)
    ax.semilogy([kth[best]], [iae[best]], "*", color="C3", ms=12, label=f"best k_th = {kth[best]:.3f}")
    ax.set_xlabel("k_th")
    ax.set_ylabel("mean validation IAE (rad s)", color="C0")
    twin = ax.twinx()
    twin.plot(kth, eff, "s--", color="C1", ms=3, lw=0.9)
    twin.set_ylabel("mean validation efficiency", color="C1")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper center")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    return True


def plot_frontier(frontier: dict[str, Any], groups: Sequence[dict], path: str | Path, title: str) -> None:
    """The baseline's k_th frontier (``Frontier.to_json()``) with every seed's point and each group's IQM + CI.

    Axes: mean efficiency (x) against mean IAE (y, log): the frontier's interpolation (piecewise linear in
    efficiency and log IAE) is the straight line between its Pareto points on these axes.
    """
    fig, ax = _figure(figsize=(8, 6.6 + 0.16 * len(groups)))
    pts = frontier["points"]
    dominated = [p for p in pts if not p["pareto"] and p["mean_efficiency"] is not None]
    pareto = sorted((p for p in pts if p["pareto"]), key=lambda p: p["mean_efficiency"])
    if dominated:
        ax.scatter([p["mean_efficiency"] for p in dominated], [p["mean_iae"] for p in dominated], s=10,
                   color="0.65", label="baseline k_th (dominated)")
    ax.plot([p["mean_efficiency"] for p in pareto], [p["mean_iae"] for p in pareto], "k.-", ms=5, lw=1.2,
            label="baseline frontier (Pareto k_th)")
    marks = pareto if len(pareto) <= 6 else [pareto[i] for i in np.unique(np.linspace(0, len(pareto) - 1, 6).round()
                                                                          .astype(int))]
    for p in marks:
        ax.annotate(f"{p['kth']:g}", (p["mean_efficiency"], p["mean_iae"]), textcoords="offset points",
                    xytext=(4, -10), fontsize=7, color="0.3")
    for i, g in enumerate(groups):
        color = f"C{i % 10}"
        seeds = g["per_seed"]
        ax.scatter([s["mean_efficiency"] for s in seeds], [s["mean_iae"] for s in seeds], s=18, color=color,
                   alpha=0.7)
        f = g.get("frontier")
        if f is None:
            continue
        x, y = f["mean_efficiency_iqm"], f["mean_iae_iqm"]
        (xl, xh), (yl, yh) = f["mean_efficiency_ci95"], f["mean_iae_ci95"]
        ax.errorbar([x], [y], xerr=[[x - xl], [xh - x]], yerr=[[y - yl], [yh - y]], fmt="*", ms=13, color=color,
                    mec="k", capsize=3, label=f"{g['group']} ({len(seeds)} seeds, dots; star: IQM with 95 % CI): "
                    f"{f['iae_ratio_matched_efficiency_iqm']:.2f} x the frontier's IAE at matched efficiency")
    ax.set_yscale("log")
    # beyond its ends the frontier is held at the nearer end (the rule of the matched comparisons)
    lo, hi = ax.get_xlim()
    ends = (pareto[0], pareto[-1])
    ax.plot([lo, ends[0]["mean_efficiency"]], [ends[0]["mean_iae"]] * 2, "k:", lw=1.0)
    ax.plot([ends[1]["mean_efficiency"], hi], [ends[1]["mean_iae"]] * 2, "k:", lw=1.0,
            label="beyond the ends: the nearer end")
    ax.set_xlim(lo, hi)
    ax.set_xlabel("mean efficiency")
    ax.set_ylabel("mean IAE (rad s)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1)  # below: never over a point
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


# ---------------------------------------------------------------------------
# the README's headline (orv_gym.evaluation.headline)


def plot_headline_reference(trajectories: Sequence[dict], path: str | Path) -> None:
    """The reference case per valve (columns): angle against the reference, and the tracking error, per policy."""
    valves = [v for v in VALVES if any(t["valve"] == v for t in trajectories)]
    fig, axes = _figure(2, len(valves), figsize=(5.2 * len(valves), 5.6), sharex=True, squeeze=False)
    for j, valve in enumerate(valves):
        mine = [t for t in trajectories if t["valve"] == valve]
        top, bottom = axes[0][j], axes[1][j]
        top.plot(mine[0]["time"], np.degrees(mine[0]["reference"]), "k--", lw=1.2, label="reference")
        for i, tr in enumerate(mine):
            label = tr["policy"].replace("baseline:kth=", "baseline, k_th = ")
            top.plot(tr["time"], np.degrees(tr["angle"]), color=f"C{i}", lw=1.3, label=label)
            bottom.plot(tr["time"], np.degrees(tr["reference"] - tr["angle"]), color=f"C{i}", lw=1.3)
        c = mine[0]["condition"]
        top.set_title(f"{valve.upper()}: {c.dtheta_deg:g} deg rise, {c.mass_kg:g} kg, {c.period_s:g} s")
        top.legend(fontsize=8, loc="lower right")
        bottom.axhline(0, color="0.6", lw=0.8)
        bottom.set_xlabel("time (s)")
        if j == 0:
            top.set_ylabel("arm angle (deg)")
            bottom.set_ylabel("error: reference - angle (deg)")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def _condition_means(rows: Sequence[dict], policy: str, valve: str) -> tuple[float, float] | None:
    """(mean IAE, mean efficiency) of one policy on one valve over its rows (efficiency where defined)."""
    mine = [r for r in rows if r["policy"] == policy and r["valve"] == valve and r["iae"] is not None]
    eff = mean_of(r["efficiency"] for r in mine)
    if not mine or eff is None:
        return None
    return float(np.mean([r["iae"] for r in mine])), float(eff)


# the k_th values a trade-off figure names (the rest of a sweep stays unlabelled, so that labels do not pile up)
LABELLED_KTH = (1.0, 0.95, 0.9, 0.85, 0.8, 0.7, 0.6, 0.5, 0.4)


def _legible_labels(points: Sequence[tuple[float, tuple[float, float]]],
                    min_separation: float = 0.07) -> list[tuple[float, tuple[float, float]]]:
    """The points to label: round k_th values only, each at least ``min_separation`` of the axes' spans (log IAE,
    efficiency) from every label kept before it, so that no two labels overlap."""
    if not points:
        return []
    logs = [math.log10(p[0]) for _, p in points]
    effs = [p[1] for _, p in points]
    span_x = (max(logs) - min(logs)) or 1.0
    span_y = (max(effs) - min(effs)) or 1.0
    kept: list[tuple[float, tuple[float, float]]] = []
    for kth, (iae, eff) in points:
        if not any(abs(kth - k) < 1e-9 for k in LABELLED_KTH):
            continue
        x, y = (math.log10(iae) - min(logs)) / span_x, (eff - min(effs)) / span_y
        if all(math.hypot(x - (math.log10(i) - min(logs)) / span_x, y - (e - min(effs)) / span_y) >= min_separation
               for _, (i, e) in kept):
            kept.append((kth, (iae, eff)))
    return kept


def plot_tradeoff(rows: Sequence[dict], over_seeds: dict, path: str | Path) -> None:
    """Mean IAE against mean efficiency per valve: the baseline at every k_th in ``rows``, every learned seed.

    ``rows``: an evaluation's results (one per policy, valve and condition); ``over_seeds``: its
    over_seeds.json, which groups the seeds (the median seed drawn larger). All means are over the
    same conditions, the evaluation's.
    """
    from matplotlib.ticker import NullFormatter

    valves = [v for v in VALVES if any(r["valve"] == v for r in rows)]
    fig, axes = _figure(1, len(valves), figsize=(5.6 * len(valves), 4.6), squeeze=False)
    for j, valve in enumerate(valves):
        ax = axes[0][j]
        base = sorted({(r["kth"], r["policy"]) for r in rows if r["kind"] == "baseline" and r["valve"] == valve})
        points: list[tuple[float, tuple[float, float]]] = []
        for kth, policy in base:
            means = _condition_means(rows, policy, valve)
            if means is not None:
                points.append((kth, means))
        if points:
            ax.plot([p[0] for _, p in points], [p[1] for _, p in points], "o-", color="k", ms=5, lw=1.0,
                    label="baseline at each evaluated k_th")
            for kth, (iae, eff) in _legible_labels(points):
                ax.annotate(f"{kth:g}", (iae, eff), textcoords="offset points", xytext=(4, 3), fontsize=7,
                            annotation_clip=True)
            ax.plot([], [], " ", label="numbers: the baseline's k_th")
        groups = [g for g in over_seeds["groups"] if g["valve"] == valve]
        for i, g in enumerate(groups):
            seeds: list[tuple[dict, tuple[float, float]]] = []
            for s in g["per_seed"]:
                means = _condition_means(rows, s["policy"], valve)
                if means is not None:
                    seeds.append((s, means))
            if not seeds:
                continue
            ax.scatter([p[0] for _, p in seeds], [p[1] for _, p in seeds], s=18, color=f"C{i % 10}", alpha=0.8,
                       label=f"{g['group']} ({len(seeds)} seeds; large: median seed)")
            median = [p for s, p in seeds if s["seed"] == g["median_seed"]]
            if median:
                ax.scatter([median[0][0]], [median[0][1]], s=80, color=f"C{i % 10}", edgecolor="k", zorder=3)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("mean IAE over the conditions (rad s)")
        ax.set_ylabel("mean efficiency")
        ax.set_title(f"{valve.upper()}: tracking against efficiency")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6.5, loc="best")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
