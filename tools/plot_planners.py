"""Figure: every registered planner's path from one start, over the paper's field.

    python tools/plot_planners.py [--start X Y] [--out docs/planners.png]

OMPL's control planners (`tools/bench_ompl.py`) are drawn too when `ompl` imports.

Matplotlib with the Agg backend; the field, boxes and target are drawn from the Problem.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from bench_planners import paper_problem  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from ras_mav.planning import registry  # noqa: E402
from ras_mav.planning.base import StopCondition  # noqa: E402
from ras_mav.verify import verify  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--start", type=float, nargs=2, default=(0.5, 0.5))
    ap.add_argument("--out", default="docs/planners.png")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    problem = paper_problem((a.start[0], 0.0, a.start[1], 0.0))
    fig, ax = plt.subplots(figsize=(6, 6))
    f = problem.field
    ax.set_xlim(f.x_lo, f.x_hi)
    ax.set_ylim(f.y_lo, f.y_hi)
    for b in problem.unsafe:
        ax.add_patch(Rectangle((b.x_lo, b.y_lo), b.x_hi - b.x_lo, b.y_hi - b.y_lo,
                               color="tab:red", alpha=0.4))
    t = problem.target.box
    ax.add_patch(Rectangle((t.x_lo, t.y_lo), t.x_hi - t.x_lo, t.y_hi - t.y_lo,
                           color="tab:green", alpha=0.3))
    paths = []
    for name in registry.names():
        spec = registry.get(name)
        res = spec.solve(problem, spec.make_params({}), np.random.default_rng(a.seed),
                         StopCondition(time_limit_s=300.0))
        paths.append((name, res.plan))
    try:
        from bench_ompl import PLANNERS, available, plan_ompl
    except ImportError:
        pass
    else:
        for name in PLANNERS:
            if not available(name):
                paths.append((f"ompl-{name}", plan_ompl(problem, name, a.seed, 60.0)[0]))
    for name, plan in paths:
        if plan is None:
            continue
        ok = "verified" if verify(problem, plan).ok else "NOT verified"
        s = plan.states
        style = "--" if name.startswith("ompl") else "-"
        ax.plot(s[:, 0], s[:, 2], style, lw=1.5,
                label=f"{name}: {plan.duration_s:.1f} s ({ok})")
    ax.plot(*a.start, "ko")
    ax.set_aspect("equal")
    ax.set_title(f"Paths from ({a.start[0]:g}, {a.start[1]:g}) at rest")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    print(out)


if __name__ == "__main__":
    main()
