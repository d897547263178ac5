"""Report figures (matplotlib Agg), each returned as PNG bytes for embedding in the HTML.

The field figure is the paper's Fig. 1 with the flown path over the planned one; the series
figures are Fig. 4/5 style, planned dashed and flown solid, with mode changes and failsafes
as labelled vertical lines, so a reader sees where a deviation began relative to them.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ras_mav.model import Problem  # noqa: E402
from ras_mav.plan import Plan  # noqa: E402
from ras_mav.plots import dense_path, draw_field  # noqa: E402

_DPI = 100
_PLAN, _FLOWN, _BASE = "tab:blue", "tab:orange", "0.45"


@dataclass
class Marker:
    t_s: float
    label: str
    kind: str  # "mode", "failsafe", "violation", "replan"


def _png(fig: plt.Figure) -> bytes:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=_DPI)
    plt.close(fig)
    return buf.getvalue()


def _mark(ax: plt.Axes, markers: list[Marker], label_top: bool = True) -> None:
    colors = {"mode": "0.35", "failsafe": "tab:red", "violation": "crimson",
              "replan": "tab:purple"}
    lo, hi = ax.get_xlim()
    for m in markers:
        if not lo <= m.t_s <= hi:
            continue
        ax.axvline(m.t_s, color=colors.get(m.kind, "0.5"), linewidth=0.9,
                   linestyle="-" if m.kind == "violation" else ":")
        if label_top:
            ax.text(m.t_s, 1.0, f" {m.label}", transform=ax.get_xaxis_transform(),
                    rotation=90, va="top", ha="left", fontsize=7, color=colors.get(m.kind))


def field_figure(problem: Problem, plan: Plan | None, flown_xy: np.ndarray,
                 violation_xy: tuple[float, float] | None = None,
                 baseline_xy: np.ndarray | None = None, title: str = "",
                 transit: Plan | None = None,
                 replans_xy: list[np.ndarray] | None = None) -> bytes:
    """Field, boxes and target; planned path dashed (the transit to its start dotted),
    flown path solid (all of its airborne time), start, violation, and each plan made in
    flight (dotted purple, its start marked)."""
    fig, ax = plt.subplots(figsize=(6.2, 6.4))
    draw_field(ax, problem)
    if transit is not None and transit.n_steps:
        d = dense_path(transit)
        ax.plot(d[:, 0], d[:, 1], ":", color=_PLAN, linewidth=1.6, label="planned transit",
                zorder=4)
    if plan is not None:
        d = dense_path(plan)
        ax.plot(d[:, 0], d[:, 1], "--", color=_PLAN, linewidth=1.6, label="planned", zorder=4)
    for i, r in enumerate(replans_xy or []):
        ax.plot(r[:, 0], r[:, 1], ":", color="tab:purple", linewidth=2.2, zorder=6,
                label="replanned" if i == 0 else None)
        ax.plot(r[0, 0], r[0, 1], ">", color="tab:purple", markersize=7, zorder=7)
    if baseline_xy is not None and len(baseline_xy):
        ax.plot(baseline_xy[:, 0], baseline_xy[:, 1], "-", color=_BASE, linewidth=1.4,
                label="baseline flown", zorder=4)
    if len(flown_xy):
        ax.plot(flown_xy[:, 0], flown_xy[:, 1], "-", color=_FLOWN, linewidth=2.0,
                label="flown", zorder=5)
        ax.plot(flown_xy[-1, 0], flown_xy[-1, 1], "s", color=_FLOWN, markersize=5, zorder=6)
    x0 = problem.x0
    ax.plot(x0[0], x0[2], "o", color="black", markersize=6, label="start", zorder=6)
    if violation_xy is not None:
        ax.plot(*violation_xy, "X", color="crimson", markersize=12, label="first violation",
                zorder=7)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return _png(fig)


def series_figure(t_plan_s: np.ndarray, plan_v: np.ndarray, plan_u: np.ndarray,
                  t_flown_s: np.ndarray, flown_v: np.ndarray, flown_u: np.ndarray,
                  markers: list[Marker], v_max: float, u_max: float) -> bytes:
    """Velocities (top) and inputs (bottom) per field axis: planned dashed, flown solid.
    plan_v, plan_u, flown_v, flown_u: (K, 2) in field units per s and per s²."""
    fig, (ax_v, ax_u) = plt.subplots(2, 1, figsize=(9.0, 6.0), sharex=True)
    for i, (name, c) in enumerate((("x", "tab:orange"), ("y", "tab:green"))):
        ax_v.plot(t_plan_s, plan_v[:, i], "--", color=c, linewidth=1.2, label=f"$v_{name}$ plan")
        ax_v.plot(t_flown_s, flown_v[:, i], "-", color=c, linewidth=1.6,
                  label=f"$v_{name}$ flown", alpha=0.85)
        if len(plan_u):
            ax_u.step(t_plan_s[: len(plan_u)], plan_u[:, i], "--", where="post", color=c,
                      linewidth=1.2, label=f"$u_{name}$ plan")
        if len(flown_u):
            ax_u.step(t_flown_s[: len(flown_u)], flown_u[:, i], "-", where="post", color=c,
                      linewidth=1.4, label=f"$u_{name}$ flown", alpha=0.85)
    for ax, lim, unit in ((ax_v, v_max, "velocity (field units/s)"),
                          (ax_u, u_max, "input u (field units/s²)")):
        ax.axhline(lim, color="tab:red", linewidth=0.6, alpha=0.6)
        ax.axhline(-lim, color="tab:red", linewidth=0.6, alpha=0.6)
        ax.set_ylabel(unit)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax_u.set_xlabel("stream time (s)")
    _mark(ax_v, markers)
    _mark(ax_u, markers, label_top=False)
    ax_v.set_title("velocities and inputs, planned vs flown", fontsize=10)
    return _png(fig)


def error_figure(t_s: np.ndarray, error_m: np.ndarray, threshold_m: float,
                 markers: list[Marker]) -> bytes:
    """Tracking error per NED axis and horizontal norm (m) against stream time."""
    fig, ax = plt.subplots(figsize=(9.0, 3.6))
    if len(t_s):
        ax.plot(t_s, error_m[:, 0], color="tab:purple", linewidth=1.0, label="north")
        ax.plot(t_s, error_m[:, 1], color="tab:cyan", linewidth=1.0, label="east")
        ax.plot(t_s, error_m[:, 2], color="0.6", linewidth=0.8, label="down")
        ax.plot(t_s, np.hypot(error_m[:, 0], error_m[:, 1]), color="black", linewidth=1.5,
                label="horizontal |e|")
    ax.axhline(threshold_m, color="tab:red", linestyle="--", linewidth=0.8,
               label=f"threshold {threshold_m:g} m")
    ax.axhline(0.0, color="0.3", linewidth=0.5)
    ax.set_xlabel("stream time (s)")
    ax.set_ylabel("flown − planned (m)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    _mark(ax, markers)
    ax.set_title("tracking error", fontsize=10)
    return _png(fig)


def interval_figure(intervals_wall_ms: np.ndarray, nominal_ms: float) -> bytes:
    """Histogram of setpoint send intervals (wall ms) around the nominal period."""
    fig, ax = plt.subplots(figsize=(5.0, 2.8))
    if len(intervals_wall_ms):
        hi = max(3 * nominal_ms, float(np.percentile(intervals_wall_ms, 99.5)))
        ax.hist(np.clip(intervals_wall_ms, 0, hi), bins=60, color="tab:blue", alpha=0.8)
        ax.set_yscale("log")
    ax.axvline(nominal_ms, color="black", linestyle="--", linewidth=0.8,
               label=f"nominal {nominal_ms:.2f} ms")
    ax.axvline(2 * nominal_ms, color="tab:red", linestyle=":", linewidth=0.8, label="gap")
    ax.set_xlabel("send interval (wall ms)")
    ax.set_ylabel("count")
    ax.legend(fontsize=7)
    ax.set_title("setpoint send intervals", fontsize=10)
    return _png(fig)
