"""Headless figures (matplotlib Agg): the paper's Fig. 1-5 for a plan (`ras-mav plan`).

The flight report's figures (flown against planned) are in analyze/figures.py, which draws
the field and the planned path with `draw_field` and `dense_path` from here. Every plotting
function takes plain values and a path and writes one PNG; none of them shows a window.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from ras_mav.fileio import write_atomic  # noqa: E402
from ras_mav.model import Problem  # noqa: E402
from ras_mav.plan import Plan  # noqa: E402
from ras_mav.planning.tree import PlannerTree  # noqa: E402

_DPI = 110
_LABELLED_BOXES = 40  # above this many boxes, their numbers are left off


def draw_field(ax: plt.Axes, problem: Problem, unit: str = "field units") -> None:
    """Field bounds, red unsafe boxes, the blue target, equal axes with labels."""
    f = problem.field
    ax.add_patch(Rectangle((f.x_lo, f.y_lo), f.x_hi - f.x_lo, f.y_hi - f.y_lo, fill=False,
                           edgecolor="black", linewidth=1.2))
    boxes = problem.unsafe
    # one collection, not a patch per box: hundreds of boxes stay fast and readable; the
    # box numbers (as in reasons such as "target inside box 2") only while they fit
    ax.add_collection(PatchCollection(
        [Rectangle((b.x_lo, b.y_lo), b.x_hi - b.x_lo, b.y_hi - b.y_lo) for b in boxes],
        facecolor="tab:red", alpha=0.35, edgecolor="tab:red",
        linewidth=0.8 if len(boxes) <= _LABELLED_BOXES else 0.3,
        label="unsafe $X_u$" if boxes else None))
    if len(boxes) <= _LABELLED_BOXES:
        for i, b in enumerate(boxes):
            ax.text((b.x_lo + b.x_hi) / 2, (b.y_lo + b.y_hi) / 2, str(i), ha="center",
                    va="center", fontsize=8, color="darkred")
    t = problem.target.box
    ax.add_patch(Rectangle((t.x_lo, t.y_lo), t.x_hi - t.x_lo, t.y_hi - t.y_lo,
                           facecolor="tab:blue", alpha=0.25, edgecolor="tab:blue",
                           label="target $X_t$"))
    pad = 0.05 * max(f.x_hi - f.x_lo, f.y_hi - f.y_lo)
    ax.set_xlim(f.x_lo - pad, f.x_hi + pad)
    ax.set_ylim(f.y_lo - pad, f.y_hi + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.grid(True, linewidth=0.3, alpha=0.5)


def dense_path(plan: Plan, per_step: int = 10) -> np.ndarray:
    """Positions (M, 2) along the plan's parabolas, per_step points per sample."""
    t = np.linspace(0.0, plan.tau_s, per_step, endpoint=False)
    s, u = plan.states[:-1], plan.inputs
    x = s[:, None, 0] + s[:, None, 1] * t + 0.5 * u[:, None, 0] * t**2
    y = s[:, None, 2] + s[:, None, 3] * t + 0.5 * u[:, None, 1] * t**2
    pts = np.stack([x.ravel(), y.ravel()], axis=1)
    return np.vstack([pts, plan.states[-1:, [0, 2]]])


def plot_plan(problem: Problem, plan: Plan | None, tree: PlannerTree | None, path: Path,
              title: str = "") -> Path:
    """Fig. 1-3: the field, the tree's branches dotted, the found path in blue."""
    fig, ax = plt.subplots(figsize=(6.4, 7.0))
    draw_field(ax, problem)
    if tree is not None and tree.size > 1:
        ax.add_collection(LineCollection(list(tree.segments()), colors="0.45", linewidths=0.5,
                                         linestyles=":", label=f"tree ({tree.size} nodes)"))
    x0 = problem.x0
    ax.plot(x0[0], x0[2], "o", color="black", markersize=6, label="start $x_0$", zorder=5)
    if plan is not None:
        d = dense_path(plan)
        ax.plot(d[:, 0], d[:, 1], "-", color="tab:blue", linewidth=2.0,
                label=f"path ({plan.duration_s:.1f} s)", zorder=4)
        r = plan.states[plan.reach_index]
        ax.plot(r[0], r[2], "*", color="navy", markersize=11, label="reach", zorder=6)
    elif tree is not None:
        ax.set_title("no path found: the tree", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def plot_path(problem: Problem, plan: Plan, path: Path, title: str = "") -> Path:
    """The path alone: samples, the parabolas between them and the speed along it."""
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    draw_field(ax, problem)
    d = dense_path(plan)
    ax.plot(d[:, 0], d[:, 1], "-", color="tab:blue", linewidth=1.0, zorder=3)
    speed = np.hypot(plan.states[:, 1], plan.states[:, 3])
    sc = ax.scatter(plan.states[:, 0], plan.states[:, 2], c=speed, s=10, cmap="viridis",
                    zorder=4, label="samples")
    fig.colorbar(sc, ax=ax, shrink=0.8, label="speed (field units/s)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or f"{plan.planner}: {plan.n_steps} steps of {plan.tau_s:g} s", fontsize=10)
    return _save(fig, path)


def plot_series(plan: Plan, path: Path, kind: str) -> Path:
    """Fig. 4 (kind="inputs"), Fig. 5 ("velocities") or positions against time."""
    fig, ax = plt.subplots(figsize=(8.5, 3.8))
    t = np.arange(plan.n_steps + 1) * plan.tau_s
    if kind == "inputs":
        for axis, name, c in ((0, "$u_x$", "tab:orange"), (1, "$u_y$", "tab:green")):
            vals = np.append(plan.inputs[:, axis], plan.inputs[-1, axis] if plan.n_steps else 0)
            ax.step(t, vals, where="post", label=name, color=c)
        ax.set_ylabel("input u (field units/s²)")
        ax.set_title("accelerations (control input u)", fontsize=10)
    elif kind == "velocities":
        ax.plot(t, plan.states[:, 1], label="$v_x$", color="tab:orange")
        ax.plot(t, plan.states[:, 3], label="$v_y$", color="tab:green")
        ax.set_ylabel("velocity (field units/s)")
        ax.set_title("velocities", fontsize=10)
    elif kind == "positions":
        ax.plot(t, plan.states[:, 0], label="x", color="tab:orange")
        ax.plot(t, plan.states[:, 2], label="y", color="tab:green")
        ax.set_ylabel("position (field units)")
        ax.set_title("positions", fontsize=10)
    else:
        raise ValueError(f"unknown series {kind!r}")
    ax.axvline(plan.reach_time_s, color="navy", linestyle="--", linewidth=0.8,
               label=f"reach ({plan.reach_time_s:.1f} s)")
    ax.set_xlabel("time (s)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, path)


def plan_figures(problem: Problem, plan: Plan | None, tree: PlannerTree | None, out_dir: Path,
                 title: str = "") -> list[Path]:
    """The five figures of a plan (or the tree alone when none was found)."""
    out_dir = Path(out_dir)
    files = [plot_plan(problem, plan, tree, out_dir / "plan.png", title)]
    if plan is not None:
        files.append(plot_path(problem, plan, out_dir / "path.png"))
        for kind in ("inputs", "velocities", "positions"):
            files.append(plot_series(plan, out_dir / f"{kind}.png", kind))
    return files


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=_DPI)
    plt.close(fig)
    return write_atomic(path, png.getvalue())
