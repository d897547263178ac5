"""OMPL's control-based planners (RRT, SST, KPIECE1) on a ras-mav Problem, for the benchmark.

    python tools/bench_ompl.py [--start X Y] [--planner RRT] [--time 10]

The adapter follows OMPL's split (Şucan, Moll & Kavraki, "The Open Motion Planning Library",
IEEE RAM 2012): state space R^4 = [px, vx, py, vy] with the field's and v_max's bounds;
control space R^2 in [-u_max, u_max]²; a state propagator that applies the exact
x' = A x + B u once per tau (OMPL's propagation step is tau, control durations 1..10
steps) and runs ras-mav's exact parabola test (`Problem.step_valid`) on every step, marking
a touching step's result invalid; a validity checker on the samples; the goal is the target
set Xt (|v| <= v_tol) whose one-step braking stop stays in the target box. OMPL's solution is
expanded to one input per tau, a braking step is appended, and the `Plan` is judged by
ras-mav's independent verifier (`verify`), never by OMPL's word. Needs `ompl` 2.x
(`pip install 'ras-mav[peers]'`).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import util as ou

from ras_mav.model import Problem
from ras_mav.plan import Plan
from ras_mav.planning.milp import finish_plan

PLANNERS = ("RRT", "SST", "KPIECE1")
_MAX_STEPS = 10  # largest control duration, in steps of tau


class _TargetGoal(ob.GoalRegion):
    """Xt whose braking stop (one step, u = -v / tau) ends inside the target box."""

    def __init__(self, si, problem: Problem) -> None:
        super().__init__(si)
        self._box, self._vt = problem.target.box, problem.target.v_tol
        self._half_tau = 0.5 * problem.dynamics.tau_s
        self.setThreshold(1e-9)  # OMPL counts distance < threshold as satisfied

    def distanceGoal(self, s) -> float:  # noqa: N802 - OMPL's name
        b, d = self._box, 0.0
        for ip, iv, lo, hi in ((0, 1, b.x_lo, b.x_hi), (2, 3, b.y_lo, b.y_hi)):
            for p in (s[ip], s[ip] + s[iv] * self._half_tau):
                d += max(lo - p, 0.0, p - hi)
            d += max(abs(s[iv]) - self._vt, 0.0)
        return d


def make_setup(problem: Problem, planner: str):
    """An OMPL control SimpleSetup for the problem, with planner RRT, SST or KPIECE1."""
    dyn, f = problem.dynamics, problem.field
    space = ob.RealVectorStateSpace(4)
    bounds = ob.RealVectorBounds(4)
    for i, (lo, hi) in enumerate(((f.x_lo, f.x_hi), (-dyn.v_max, dyn.v_max),
                                  (f.y_lo, f.y_hi), (-dyn.v_max, dyn.v_max))):
        bounds.setLow(i, lo)
        bounds.setHigh(i, hi)
    space.setBounds(bounds)
    cspace = oc.RealVectorControlSpace(space, 2)
    cbounds = ob.RealVectorBounds(2)
    cbounds.setLow(-dyn.u_max)
    cbounds.setHigh(dyn.u_max)
    cspace.setBounds(cbounds)
    ss = oc.SimpleSetup(cspace)
    tau = dyn.tau_s

    def valid(s) -> bool:
        return bool(problem.state_valid(np.array([s[0], s[1], s[2], s[3]])))

    def propagate(start, control, duration, result) -> None:
        x = np.array([start[0], start[1], start[2], start[3]])
        u = np.array([control[0], control[1]])
        for _ in range(max(1, int(round(duration / tau)))):
            if not problem.step_valid(x, u):
                x = np.array([f.x_lo - 1.0, 0.0, f.y_lo - 1.0, 0.0])  # invalid on purpose
                break
            x = dyn.step(x, u)
        for i in range(4):
            result[i] = float(x[i])

    ss.setStateValidityChecker(valid)
    ss.setStatePropagator(propagate)
    si = ss.getSpaceInformation()
    si.setPropagationStepSize(tau)
    si.setMinMaxControlDuration(1, _MAX_STEPS)
    start = space.allocState()
    for i in range(4):
        start[i] = float(problem.x0[i])
    ss.setStartState(start)
    ss.setGoal(_TargetGoal(si, problem))
    ss.setPlanner({"RRT": oc.RRT, "SST": oc.SST, "KPIECE1": oc.KPIECE1}[planner](si))
    return ss


def plan_ompl(problem: Problem, planner: str, seed: int, time_limit_s: float = 10.0):
    """(Plan or None, seconds, exact): OMPL's solution expanded to tau steps plus braking."""
    _seed_once(seed)
    ss = make_setup(problem, planner)
    t0 = time.perf_counter()
    ss.solve(time_limit_s)
    dt = time.perf_counter() - t0
    exact = ss.getProblemDefinition().hasExactSolution()
    if not exact:
        return None, dt, False
    path = ss.getSolutionPath()
    tau = problem.dynamics.tau_s
    rows = []
    for i in range(path.getControlCount()):
        c = path.getControl(i)
        reps = max(1, int(round(path.getControlDuration(i) / tau)))
        rows += [[c[0], c[1]]] * reps
    inputs = np.array(rows, float).reshape(-1, 2)
    inputs = np.vstack([inputs[:_first_goal(problem, inputs)], np.zeros((1, 2))])
    plan = finish_plan(problem, inputs, f"ompl-{planner}", {"time_limit_s": time_limit_s},
                       {"planning_time_s": dt}, seed)
    return plan, dt, True


def _first_goal(problem: Problem, inputs: np.ndarray) -> int:
    """First sample at which the goal holds: OMPL tests it only at a control's end, so a
    multi-step control may pass through the target and leave it again before then."""
    states = problem.dynamics.rollout(problem.x0, inputs)
    half_tau, b = 0.5 * problem.dynamics.tau_s, problem.target.box
    for k, x in enumerate(states):
        stop = x[[0, 2]] + x[[1, 3]] * half_tau
        if problem.in_target(x) and b.contains(float(stop[0]), float(stop[1])):
            return k
    return len(inputs)


_SEEDED: list[int] = []


def _seed_once(seed: int) -> None:
    """OMPL's RNG takes one global seed, before its first draw; later runs continue it."""
    if not _SEEDED:
        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        ou.RNG.setSeed(int(seed) + 1)  # OMPL wants a positive seed
        _SEEDED.append(seed)


class _Result:
    """Just enough of a PlanResult for the benchmark's row()."""

    def __init__(self, plan: Plan | None) -> None:
        from ras_mav.planning.base import PlanStatus

        self.plan = plan
        self.status = PlanStatus.EXACT_SOLUTION if plan is not None else PlanStatus.TIMEOUT
        self.stats: dict = {}


def available(name: str) -> str:
    """"" when the planner can be built from Python here, else why not."""
    try:
        make_setup(_probe_problem(), name)
    except TypeError as exc:  # e.g. a class bound without a constructor
        return f"{name}: {exc}"
    return ""


def _probe_problem() -> Problem:
    from bench_planners import paper_problem

    return paper_problem((0.5, 0.0, 0.5, 0.0))


def ompl_rows(problems, n_star, reps, row, time_limit_s: float = 10.0):
    """(rows, note): one row per OMPL planner that builds, with the benchmark's row()."""
    out, missing = [], []
    for name in PLANNERS:
        why = available(name)
        if why:
            missing.append(why)
            continue
        runs, idx = [], {}
        for i, p in enumerate(problems):
            for seed in range(reps):
                plan, dt, _ = plan_ompl(p, name, seed, time_limit_s)
                idx[len(runs)] = n_star.get(i)
                runs.append((p, _Result(plan), dt))
        out.append(row(f"ompl-{name}", runs, idx))
    note = (f"\nOMPL {ompl_version()}, Python callbacks (propagator with the exact step test, "
            f"validity checker), {time_limit_s:g} s per run, {reps} runs per start (OMPL's "
            f"global RNG seeded once, then continued).")
    if missing:
        note += " Not run: " + "; ".join(missing) + " (not constructible from the Python " \
                "bindings of this ompl release)."
    return out, note + "\n"


def ompl_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ompl")
    except PackageNotFoundError:
        return "(version unknown)"


def main() -> None:
    from bench_planners import paper_problem

    from ras_mav.verify import verify

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--start", type=float, nargs=2, default=(0.5, 0.5))
    ap.add_argument("--planner", choices=PLANNERS, default="RRT")
    ap.add_argument("--time", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    problem = paper_problem((a.start[0], 0.0, a.start[1], 0.0))
    plan, dt, exact = plan_ompl(problem, a.planner, a.seed, a.time)
    if plan is None:
        print(f"{a.planner}: no exact solution in {dt:.3f} s")
        return
    v = verify(problem, plan)
    print(f"{a.planner}: {dt * 1e3:.1f} ms, {plan.duration_s:.1f} s flight, verified {v.ok}"
          + ("" if v.ok else f" ({v.first_violation.name})"))


if __name__ == "__main__":
    main()
