"""Campaign figures (Agg, PNG bytes): start outcomes over the field, pass rates, distributions.

Rows are plain dicts (a results table's `to_pylist()`); mission geometry comes from DIR's
campaign.json (`{"field": [x_lo, x_hi, y_lo, y_hi], "unsafe": [...], "target": [...]}`).
"""

from __future__ import annotations

import io
import math
from collections import defaultdict
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

OUTCOMES = ("solved", "infeasible", "invalid", "failed")
COLOURS = {"solved": "#2a9d3f", "infeasible": "#f4a300", "invalid": "#9a9a9a",
           "failed": "#d62828"}
_RANK = {"solved": 0, "invalid": 1, "infeasible": 2, "failed": 3}  # worst outcome shown
MAX_PANELS = 12
Row = dict[str, Any]


def outcome(row: Row) -> str:
    if row["status"] in ("infeasible", "invalid"):
        return str(row["status"])
    return "solved" if row.get("passed") else "failed"


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _draw_field(ax: Any, geo: dict[str, Any]) -> None:
    fx0, fx1, fy0, fy1 = geo["field"]
    ax.add_patch(Rectangle((fx0, fy0), fx1 - fx0, fy1 - fy0, fill=False, lw=1.2, ec="black"))
    for x0, x1, y0, y1 in geo["unsafe"]:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc="#444444", alpha=0.35, ec="none"))
    tx0, tx1, ty0, ty1 = geo["target"]
    ax.add_patch(Rectangle((tx0, ty0), tx1 - tx0, ty1 - ty0, fill=False, ec="#2a9d3f", lw=1.5,
                           hatch="//"))
    pad = 0.05 * max(fx1 - fx0, fy1 - fy0)
    ax.set_xlim(fx0 - pad, fx1 + pad)
    ax.set_ylim(fy0 - pad, fy1 + pad)
    ax.set_aspect("equal")


def starts_figure(rows: list[Row], geometry: dict[str, dict[str, Any]]) -> bytes:
    """One panel per (mission, planner, air level): each start coloured by its worst outcome
    over seeds and faults; a short line shows a start's velocity."""
    panels: dict[tuple[str, str, str], dict[tuple[float, ...], str]] = defaultdict(dict)
    for r in rows:
        key = (r["mission"], r["planner"], r["air"])
        s = (r["start_x"], r["start_vx"], r["start_y"], r["start_vy"])
        o = outcome(r)
        old = panels[key].get(s)
        if old is None or _RANK[o] > _RANK[old]:
            panels[key][s] = o
    keys = sorted(panels)[:MAX_PANELS]
    ncol = min(len(keys), 3) or 1
    nrow = max(1, math.ceil(len(keys) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 4.2 * nrow), squeeze=False)
    for ax in axes.ravel()[len(keys):]:
        ax.axis("off")
    for ax, key in zip(axes.ravel(), keys, strict=False):
        mission, planner, air = key
        if mission in geometry:
            _draw_field(ax, geometry[mission])
        pts = panels[key]
        n = max(1, len(pts))
        size = max(6.0, min(60.0, 3000.0 / n))
        for o in OUTCOMES:
            xs = [(s[0], s[2], s[1], s[3]) for s, v in pts.items() if v == o]
            if not xs:
                continue
            ax.scatter([p[0] for p in xs], [p[1] for p in xs], s=size, c=COLOURS[o],
                       label=f"{o} ({len(xs)})", edgecolors="none", zorder=3)
            moving = [p for p in xs if p[2] or p[3]]
            if moving:
                ax.quiver([p[0] for p in moving], [p[1] for p in moving],
                          [p[2] for p in moving], [p[3] for p in moving], color=COLOURS[o],
                          angles="xy", scale_units="xy", scale=4.0, width=0.004, zorder=3)
        title = f"{mission}: {planner}" + (f", air {air}" if air != "none" else "")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=4, fontsize=7,
                  frameon=False, handletextpad=0.2, columnspacing=0.8)
        ax.set_xlabel("x (field units)")
        ax.set_ylabel("y (field units)")
    fig.suptitle("Start positions by outcome (worst over seeds and faults)", fontsize=11)
    return _png(fig)


def pass_rates(rows: list[Row]) -> list[dict[str, Any]]:
    """Per (planner, air, fault): cases, feasible cases, passed, pass rate among feasible
    starts."""
    groups: dict[tuple[str, str, str], list[Row]] = defaultdict(list)
    for r in rows:
        groups[(r["planner"], r["air"], r["fault"])].append(r)
    out = []
    for (planner, air, fault), rs in sorted(groups.items()):
        feasible = [r for r in rs if r["status"] not in ("infeasible", "invalid")]
        passed = sum(bool(r.get("passed")) for r in feasible)
        out.append({"planner": planner, "air": air, "fault": fault, "cases": len(rs),
                    "feasible": len(feasible),
                    "passed": passed,
                    "rate": passed / len(feasible) if feasible else math.nan})
    return out


def pass_rate_figure(rates: list[dict[str, Any]]) -> bytes:
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(rates) + 2), 3.2))
    labels = [f"{r['planner']}\nair {r['air']}\nfault {r['fault']}" for r in rates]
    vals = [0.0 if math.isnan(r["rate"]) else 100 * r["rate"] for r in rates]
    bars = ax.bar(range(len(rates)), vals, color="#3a6ea5")
    for b, r in zip(bars, rates, strict=True):
        ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 1,
                f"{r['passed']}/{r['feasible']}", ha="center", fontsize=8)
    ax.set_xticks(range(len(rates)), labels, fontsize=8)
    ax.set_ylim(0, 110)
    ax.set_ylabel("passed, % of feasible starts")
    ax.set_title("Pass rate per planner, air level and fault", fontsize=10)
    return _png(fig)


def distributions_figure(rows: list[Row]) -> bytes:
    """Planning time, planned flight time, and clearance (truth in fly mode, plan otherwise)."""
    fly = any(r["mode"] == "fly" for r in rows)
    series = [
        ("planning time (ms)", [1e3 * r["planning_time_s"] for r in rows
                                if r.get("planning_time_s") is not None]),
        ("planned flight time (s)", [r["flight_duration_s"] for r in rows
                                     if r.get("flight_duration_s") is not None]),
    ]
    if fly:
        series.append(("truth min clearance (m)", [r["truth_min_clearance_m"] for r in rows
                                                   if r.get("truth_min_clearance_m")
                                                   is not None]))
        series.append(("flown time, vehicle (s)", [r["flight_time_s"] for r in rows
                                                   if r.get("flight_time_s")]))
    else:
        series.append(("plan min clearance (field units)",
                       [r["min_clearance"] for r in rows if r.get("min_clearance") is not None]))
    fig, axes = plt.subplots(1, len(series), figsize=(3.6 * len(series), 3.0), squeeze=False)
    for ax, (label, vals) in zip(axes.ravel(), series, strict=True):
        if vals:
            bins: Any = min(40, max(5, len(vals) // 5))
            if label.startswith("planning") and min(vals) > 0 and max(vals) > 20 * min(vals):
                ax.set_xscale("log")  # a few slow plans would hide the rest on a linear axis
                bins = np.geomspace(min(vals), max(vals), bins + 1)
            ax.hist(vals, bins=bins, color="#3a6ea5")
            med = sorted(vals)[len(vals) // 2]
            ax.axvline(med, color="black", lw=1, ls="--")
            ax.set_title(f"{label}\nmedian {med:.3g}, n = {len(vals)}", fontsize=9)
        else:
            ax.set_title(f"{label}\n(no values)", fontsize=9)
        ax.set_ylabel("cases")
    fig.tight_layout()
    return _png(fig)
