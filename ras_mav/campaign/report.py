"""DIR/report.html from DIR's results alone (self-contained: figures inline as base64 PNG).

What a reader needs first: how many cases, how many passed, where the starts fail (the
field picture per planner and air level), pass rates per air level and fault, the spread of
planning time, flight time and clearance, and the worst cases with their ids and logs.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

from ras_mav.campaign import figures as F
from ras_mav.campaign.results import MANIFEST, RESULTS, read_results
from ras_mav.errors import UsageError

WORST = 25
_CSS = """body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1200px;color:#222}
table{border-collapse:collapse;margin:.6em 0;font-size:13px}td,th{border:1px solid #ccc;
padding:3px 7px;text-align:left}th{background:#f0f0f0}td.n{text-align:right}
img{max-width:100%;border:1px solid #eee}code{font-size:12px}.bad{color:#b00}"""


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,' \
           f'{base64.b64encode(png).decode()}">'


def _table(head: list[str], rows: list[list[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f'<td class="n">{"" if math.isnan(v) else f"{v:.3g}"}</td>'
        if isinstance(v, int) and not isinstance(v, bool):
            return f'<td class="n">{v}</td>'
        return f"<td>{v if isinstance(v, _Raw) else html.escape(str(v))}</td>"

    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(cell(v) for v in r) + "</tr>" for r in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


class _Raw(str):
    """Already-escaped HTML for a table cell."""


def _badness(r: dict[str, Any]) -> tuple[int, float]:
    """Failures first, then the smallest clearance (truth in fly mode)."""
    failed = F.outcome(r) == "failed"
    clear = r.get("truth_min_clearance_m") if r["mode"] == "fly" else r.get("min_clearance")
    return (0 if failed else 1, math.inf if clear is None else float(clear))


def _worst(rows: list[dict[str, Any]]) -> str:
    cand = [r for r in rows if r["status"] not in ("infeasible", "invalid")]
    cand.sort(key=_badness)
    out = []
    for r in cand[:WORST]:
        log = r.get("log_path")
        link = _Raw(f'<a href="{html.escape(log)}">{html.escape(log)}</a>') if log else ""
        clear = r.get("truth_min_clearance_m") if r["mode"] == "fly" else r.get("min_clearance")
        out.append([_Raw(f"<code>{r['case_id']}</code>"), r["mission"], r["planner"],
                    f"({r['start_x']:.3g}, {r['start_vx']:.3g}, {r['start_y']:.3g}, "
                    f"{r['start_vy']:.3g})", r["air"], r["seed"], r["fault"], r["status"],
                    "yes" if r.get("passed") else "no",
                    math.nan if clear is None else float(clear), r.get("message") or "", link])
    return _table(["case_id", "mission", "planner", "start (x, vx, y, vy)", "air", "seed",
                   "fault", "status", "passed", "clearance", "message", "log"], out)


def render(rows: list[dict[str, Any]], manifest: dict[str, Any]) -> str:
    geometry = manifest.get("missions", {})
    name = html.escape(str(manifest.get("name", "campaign")))
    mode = manifest.get("mode", "")
    statuses = Counter(r["status"] for r in rows)
    passed = sum(bool(r.get("passed")) for r in rows)
    feasible = sum(r["status"] not in ("infeasible", "invalid") for r in rows)
    rates = F.pass_rates(rows)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{name}</title>"
             f"<style>{_CSS}</style></head><body><h1>Campaign {name} ({html.escape(mode)})</h1>"]
    counts = html.escape(", ".join(f"{k} {v}" for k, v in sorted(statuses.items())))
    parts.append(f"<p>{len(rows)} of {manifest.get('cases', '?')} cases in the results; "
                 f"{passed} passed of {feasible} with a feasible start"
                 f"{f' ({100 * passed / feasible:.1f} %)' if feasible else ''}. "
                 f"Statuses: {counts}"
                 f". Worker time {sum(r.get('wall_s') or 0 for r in rows):.1f} s.</p>")
    if not rows:
        return "".join(parts) + "<p>No results yet.</p></body></html>"
    parts.append("<h2>Starts by outcome</h2>" + _img(F.starts_figure(rows, geometry),
                                                     "start positions by outcome"))
    parts.append("<h2>Pass rates</h2>" + _img(F.pass_rate_figure(rates), "pass rates"))
    parts.append(_table(["planner", "air", "fault", "cases", "feasible", "passed", "pass rate"],
                        [[r["planner"], r["air"], r["fault"], r["cases"], r["feasible"],
                          r["passed"],
                          "" if math.isnan(r["rate"]) else f"{100 * r['rate']:.1f} %"]
                         for r in rates]))
    parts.append("<h2>Distributions</h2>" + _img(F.distributions_figure(rows),
                                                 "distributions"))
    parts.append(f"<h2>Worst cases</h2><p>Failures first, then the smallest clearance; logs "
                 f"are kept per --keep-logs.</p>{_worst(rows)}")
    return "".join(parts) + "</body></html>"


def load_manifest(out_dir: Path) -> dict[str, Any]:
    path = out_dir / MANIFEST
    if not path.exists() and not (out_dir / RESULTS).exists():
        raise UsageError("--report", "a campaign folder (with campaign.json and "
                         "results.parquet)", str(out_dir))
    try:
        return json.loads(path.read_text()) if path.exists() else {}
    except (OSError, json.JSONDecodeError) as exc:
        raise UsageError("--report", f"a readable {MANIFEST}", f"{path}: {exc}") from None


def write_report(out_dir: Path) -> Path:
    manifest = load_manifest(out_dir)
    rows = read_results(out_dir).to_pylist()
    path = out_dir / "report.html"
    tmp = path.with_name(".report.html.tmp")
    tmp.write_text(render(rows, manifest), encoding="utf-8")
    os.replace(tmp, path)
    return path


def starts_png(out_dir: Path) -> bytes:
    """The report's start-outcome picture alone (for the README)."""
    return F.starts_figure(read_results(out_dir).to_pylist(),
                           load_manifest(out_dir).get("missions", {}))
