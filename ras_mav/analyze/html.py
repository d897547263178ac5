"""The self-contained HTML report: one file, figures embedded as base64 PNG, no scripts.

Laid out for a reader who asks, in order: did it hold? if not, when, where and why? how
well did the vehicle follow the plan? was the stream and the link healthy? what happened
when? (PX4 Flight Review's order: summary, plots, then the tables behind them.)
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav.analyze import figures as drawing
from ras_mav.analyze import spec as spec_check
from ras_mav.analyze.export import write_atomic
from ras_mav.analyze.metrics import mode_changes, replan_paths
from ras_mav.analyze.report import FlightReport, _f

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1080px;margin:0 auto;
padding:1.2em 1.6em;color:#1d2330;background:#fafbfc;line-height:1.45}
h1{font-size:1.45em;margin:.2em 0}h2{font-size:1.12em;margin:1.6em 0 .5em;
border-bottom:1px solid #d8dde6;padding-bottom:.2em}
.banner{padding:.9em 1.1em;border-radius:8px;margin:.8em 0;font-size:1.05em}
.ok{background:#e5f5e8;border:1px solid #8fcf9c}.bad{background:#fde8e8;border:1px solid #ee9a9a}
.warn{background:#fff6dc;border:1px solid #e8c565;padding:.5em .9em;border-radius:6px;
margin:.4em 0}
.big{font-size:1.3em;font-weight:650}.muted{color:#667085;font-size:.9em}
table{border-collapse:collapse;margin:.4em 0 .8em;font-size:.9em;background:#fff}
th,td{border:1px solid #dde2ea;padding:.28em .6em;text-align:left;vertical-align:top}
th{background:#f0f3f7}td.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#1a7f37;font-weight:600}.fail{color:#c62828;font-weight:700}
.grid{display:grid;grid-template-columns:minmax(0,1.05fr) minmax(0,1fr);gap:1.2em;
align-items:start}
img{max-width:100%;border:1px solid #e3e7ee;border-radius:6px;background:#fff}
.cards{display:flex;gap:.8em;flex-wrap:wrap;margin:.6em 0}
.card{background:#fff;border:1px solid #dde2ea;border-radius:8px;padding:.5em .9em;
min-width:9em}.card b{display:block;font-size:1.2em}
.tl{max-height:22em;overflow:auto}
"""


def _img(png: bytes, alt: str) -> str:
    return (f'<img alt="{html.escape(alt)}" src="data:image/png;base64,'
            f'{base64.b64encode(png).decode()}">')


def _table(head: list[str], rows: list[list[Any]], num: set[int] | None = None) -> str:
    num = num or set()
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        cells = []
        for i, c in enumerate(r):
            cls = ' class="num"' if i in num else ""
            cells.append(f"<td{cls}>{c}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    return "".join(out) + "</table>"


def figures(report: FlightReport, baseline: FlightReport | None = None) -> dict[str, bytes]:
    """The report's figures as PNG bytes, by name."""
    r, prob = report, report.mission.problem
    fv = r.spec.first_violation_state
    viol_xy = (fv["x"][0], fv["x"][2]) if fv else None
    verdict = "spec held" if r.ok else f"spec violated: {fv['check'] if fv else '?'}" \
        if not r.spec.ok else "aborted"
    out = {"field": drawing.field_figure(prob, r.log.plan, r.flown_xy(), viol_xy,
                                   baseline.flown_xy() if baseline else None,
                                   f"{r.mission.name}: planned vs flown ({verdict})",
                                   transit=spec_check.transit_of(r.log),
                                   replans_xy=replan_paths(r.log))}
    markers = [drawing.Marker(e.t_s, e.text, e.kind if e.kind in ("failsafe", "replan")
                              else "mode") for e in mode_changes(r.events)]
    if fv is not None:
        markers.append(drawing.Marker(fv["t_s"], f"{fv['check']} violated", "violation"))
    s, tau = r.spec.samples, r.spec.tau_s
    t_f = r.spec.sample_t_s
    u_f = np.diff(s[:, [1, 3]], axis=0) / tau if len(s) > 1 else np.zeros((0, 2))
    plan = r.log.plan
    if plan is not None:  # the plan as the stretched stream flies it, in real time
        k = r.timing.stretch
        t_p = np.arange(plan.n_steps + 1) * plan.tau_s * k
        v_p, u_p = plan.states[:, [1, 3]] / k, plan.inputs / k**2
    else:
        t_p, v_p, u_p = t_f, np.zeros((len(t_f), 2)), np.zeros((0, 2))
    out["series"] = drawing.series_figure(t_p, v_p, u_p, t_f, s[:, [1, 3]], u_f, markers,
                                    prob.dynamics.v_max, prob.dynamics.u_max)
    out["error"] = drawing.error_figure(r.tracking.t_s, r.tracking.error_m, r.tracking.threshold_m,
                                  markers)
    nominal_ms = 1000.0 / (r.timing.rate_hz * max(r.timing.clock.rate, 1e-9))
    out["intervals"] = drawing.interval_figure(r.stream.intervals_wall_ms, nominal_ms)
    return out


def render(report: FlightReport, baseline: FlightReport | None = None,
           comparison: list[dict[str, Any]] | None = None) -> str:
    r, v = report, report.spec.verdict
    figs = figures(report, baseline)
    esc = html.escape
    fv = r.spec.first_violation_state
    parts = [f"<!doctype html><html lang=en><head><meta charset=utf-8>"
             f"<title>{esc(r.log.path.name)}: flight report</title><style>{_CSS}</style>"
             f"</head><body><h1>Flight report: {esc(r.log.path.name)}</h1>"
             f"<div class=muted>mission <b>{esc(r.mission.name)}</b> · avoid = "
             f"{esc(v.avoid.value)} · tau = {r.spec.tau_s:g} s · speed factor "
             f"{r.timing.clock.rate:.2f} · stretch {r.timing.stretch:.3f} · "
             f"{len(r.log.frames)} MAVLink frames</div>"]
    if r.ok:
        parts.append("<div class='banner ok'><span class=big>Spec held</span><br>every "
                     f"required check passed on the flown track; min clearance "
                     f"{_f(v.min_clearance)} field units.</div>")
    else:
        where = ""
        if fv is not None:
            x = fv["x"]
            where = (f"first violation: <b>{esc(fv['check'])}</b> at <b>t = {fv['t_s']:.2f}"
                     f" s</b>, at (x, y) = ({x[0]:.3f}, {x[2]:.3f}), velocity ({x[1]:.3f}, "
                     f"{x[3]:.3f}) field units/s")
        parts.append(f"<div class='banner bad'><span class=big>Spec violated</span><br>"
                     f"{where}</div>")
    for n in r.notes:
        parts.append(f"<div class=warn>{esc(n)}</div>")
    s = r.summary()
    cards = [("tracking RMS", f"{s['tracking_rms_m']:.3f} m"),
             ("tracking max", f"{s['tracking_max_m']:.3f} m"),
             ("setpoint rate", f"{r.stream.rate_hz:.1f} Hz"),
             ("late / gaps", f"{r.stream.late} / {r.stream.gaps}"),
             ("link lost", f"{int(s['link_lost'])} frames"),
             ("checked", f"{s['flight_s']:.1f} s")]
    parts.append("<div class=cards>" + "".join(f"<div class=card>{esc(k)}<b>{esc(val)}</b>"
                                               "</div>" for k, val in cards) + "</div>")
    rows = []
    for name, c in v.checks.items():
        res = "<span class=pass>ok</span>" if c.ok else "<span class=fail>FAIL</span>"
        req = "" if name in v.required else " <span class=muted>(not required)</span>"
        when = "" if c.ok or c.first_time_s is None else f"{c.first_time_s:.2f} s"
        rows.append([f"{esc(name)}{req}", res, when, esc(c.detail)])
    box_rows = [[b.index, esc(str(list(b.bounds))), _f(b.min_distance), _f(b.t_s, ".2f"),
                 _f(b.inside_s, ".2f")] for b in r.spec.boxes]
    parts.append("<h2>Spec, check by check</h2><div class=grid><div>"
                 + _img(figs["field"], "planned vs flown path over the field") + "</div><div>"
                 + _table(["check", "result", "first at", "detail"], rows)
                 + "<p class=muted>Flown track resampled at tau from the stream start; "
                 f"bounds get {v.extra.get('bound_tol', 0):g} slack for telemetry noise, "
                 "positions none.</p>"
                 + _table(["box", "bounds", "min clearance", "closest at (s)", "inside (s)"],
                          box_rows, {0, 2, 3, 4}) + "</div></div>")
    tr = r.tracking
    parts.append("<h2>Velocities and inputs</h2>" + _img(figs["series"], "velocities, inputs"))
    parts.append(f"<h2>Tracking</h2>{_img(figs['error'], 'tracking error')}"
                 + _table(["axis", "RMS (m)", "max (m)", f"above {tr.threshold_m:g} m (s)",
                           "lag (s)"],
                          [[a.axis, f"{a.rms_m:.3f}", f"{a.max_m:.3f}", f"{a.above_s:.2f}",
                            f"{a.lag_s:.2f}"] for a in tr.axes], {1, 2, 3, 4}))
    st = r.stream
    parts.append("<h2>Setpoint stream and link</h2><div class=grid><div>"
                 + _table(["", "value"], [
                     ["setpoints", st.count], ["achieved rate", f"{st.rate_hz:.2f} Hz "
                                               f"(nominal {st.nominal_hz:g})"],
                     ["mean interval (wall)", f"{st.interval_mean_wall_ms:.2f} ms"],
                     ["jitter (std, wall)", f"{st.jitter_wall_ms:.2f} ms"],
                     ["longest interval", f"{st.interval_max_wall_ms:.1f} ms wall = "
                                          f"{st.gap_max_s:.3f} s vehicle"],
                     ["gaps (> 2 periods)", st.gaps],
                     ["late sends (> 1 period)", f"{st.late} (max {st.late_max_s:.3f} s)"]])
                 + "</div><div>" + _img(figs["intervals"], "send intervals") + "</div></div>")
    parts.append(_table(["direction", "sysid/compid", "received", "lost", "loss"],
                        [[p["direction"], f"{p['sysid']}/{p['compid']}", p["received"],
                          p["lost"], f"{p['loss_pct']:.2f} %"] for p in r.link.peers],
                        {2, 3, 4}))
    if r.link.commands:
        parts.append(_table(["command", "result", "ack latency (wall ms)"],
                            [[esc(c["name"]), esc(c["result"] or "no ack"),
                              _f(c["latency_wall_ms"], ".1f")] for c in r.link.commands],
                            {2}))
    parts.append("<h2>Timeline</h2><div class=tl>"
                 + _table(["t (s)", "kind", "what"],
                          [[f"{e.t_s:.2f}", esc(e.kind), esc(e.text)] for e in r.events], {0})
                 + "</div>")
    if comparison:
        parts.append(f"<h2>Against baseline {esc(baseline.log.path.name if baseline else '')}"
                     "</h2>" + _table(["metric", "this", "baseline", "diff"],
                                      [[esc(c["metric"]), _f(c["this"], ".4g"),
                                        _f(c["baseline"], ".4g"), _f(c["diff"], "+.4g")]
                                       for c in comparison], {1, 2, 3}))
    run = r.log.metadata.get("run", {})
    if run:
        parts.append("<h2>Run</h2>" + _table(["key", "value"], [[esc(k), esc(str(val))]
                                                               for k, val in run.items()]))
    parts.append("<p class=muted>ras-mav analyze · times are stream seconds on the vehicle "
                 "clock (0 = first streamed setpoint)</p></body></html>")
    return "\n".join(parts)


def write_html(path: str | Path, report: FlightReport, baseline: FlightReport | None = None,
               comparison: list[dict[str, Any]] | None = None) -> Path:
    return write_atomic(path, render(report, baseline, comparison).encode())
