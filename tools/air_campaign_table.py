"""Issue 13's tables from an air campaign's results (`ras-mav campaign
missions/campaigns/air.toml --out DIR`): per air level and mission (robust flight against
the open-loop baseline), what the SITL's truth says, and the confusion table of the flown
(telemetry) verdict against the truth's.

    python tools/air_campaign_table.py DIR/results.parquet

"held by the truth": reached the target set and stayed in the target box to the end of the
truth record, and never touched a box. "link" flights ended on the ground side's link
watchdog or a vehicle failsafe (setpoints late): counted, and shown apart.
"""

from __future__ import annotations

import argparse
import statistics
from collections import defaultdict
from typing import Any

import pyarrow.parquet as pq

LEVELS = ("calm", "light", "moderate", "strong")
_LINK = ("link lost", "left OFFBOARD", "no vehicle state")


def _truth_held(r: dict[str, Any]) -> bool:
    clear = r.get("truth_min_clearance_m")
    return bool(r.get("truth_reached") and r.get("truth_stayed")
                and clear is not None and clear > 0.0)


def _completed(r: dict[str, Any]) -> bool:
    why = str(r.get("fly_reason") or "")
    return why.startswith("flew the plan") or why.startswith("flown track fails")


def _link(r: dict[str, Any]) -> bool:
    return any(s in str(r.get("fly_reason") or "") for s in _LINK)


def _med(xs: list[float]) -> str:
    return f"{statistics.median(xs):.2f}" if xs else "-"


def level_table(rows: list[dict[str, Any]]) -> list[str]:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(str(r["air"]), str(r["mission"]))].append(r)
    out = ["| air | mission | flights | truth box entries | truth held | aborted, safe | "
           "link/failsafe ends | telemetry held | median settle depth m (held) | "
           "median flight s (held) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for level in LEVELS:
        for (air, mission), rs in sorted(groups.items()):
            if air != level:
                continue
            n = len(rs)
            touched = sum(1 for r in rs if (r.get("truth_min_clearance_m") or 0.0) <= 0.0)
            held = [r for r in rs if _truth_held(r)]
            aborted = sum(1 for r in rs if not _completed(r) and not _link(r)
                          and (r.get("truth_min_clearance_m") or 0.0) > 0.0)
            link = sum(1 for r in rs if _link(r))
            tel = sum(1 for r in rs if r.get("flown_ok"))
            depth = [float(r["settle_depth_m"]) for r in held
                     if r.get("settle_depth_m") is not None]
            time_s = [float(r["flight_time_s"]) for r in held if r.get("flight_time_s")]
            share = f"{len(held)} ({100 * len(held) / n:.0f} %)"
            out.append(f"| {air} | {mission} | {n} | {touched} | {share} | {aborted} | {link} "
                       f"| {tel} | {_med(depth)} | {_med(time_s)} |")
    return out


def confusion(rows: list[dict[str, Any]], mission: str) -> list[str]:
    cells: dict[tuple[bool, bool], int] = defaultdict(int)
    for r in rows:
        if r["mission"] == mission:
            cells[(bool(r.get("flown_ok")), _truth_held(r))] += 1
    return [f"**{mission}** (all levels)", "",
            "| telemetry verdict \\ truth | held | broken |", "|---|---|---|",
            f"| held | {cells[(True, True)]} | **{cells[(True, False)]}** (false held) |",
            f"| failed or aborted | {cells[(False, True)]} | {cells[(False, False)]} |"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="results.parquet of an air campaign")
    a = ap.parse_args()
    rows = pq.read_table(a.results).to_pylist()
    print("\n".join(level_table(rows)))
    for mission in sorted({str(r["mission"]) for r in rows}):
        print()
        print("\n".join(confusion(rows, mission)))


if __name__ == "__main__":
    main()
