"""The result row's columns (name, Arrow type name, meaning), without importing pyarrow, so
that workers (which only build rows) stay light; results.py makes the Arrow schema."""

from __future__ import annotations

from typing import Any

# Column, type, meaning (units in the names; field units where not said otherwise).
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("case_id", "string", "hash of the case's parameters"),
    ("mode", "string", "plan | fly"),
    ("mission", "string", "mission name"),
    ("mission_file", "string", "as written in the spec"),
    ("planner", "string", "planner name"),
    ("planner_seed", "int64", "seed given to the planner"),
    ("repeat", "int64", "0 .. repeats-1"),
    ("start_x", "float64", "start position x"),
    ("start_vx", "float64", "start velocity x"),
    ("start_y", "float64", "start position y"),
    ("start_vy", "float64", "start velocity y"),
    ("air", "string", "air level name (plan mode: none)"),
    ("seed", "int64", "air seed: SITL disturbances and wind direction"),
    ("wind_n_mps2", "float64", "the wind flown, north"),
    ("wind_e_mps2", "float64", "the wind flown, east"),
    ("fault", "string", "fault level name"),
    ("clock", "string", "fly mode: 'wall xS' (lockstep later)"),
    ("status", "string", "solved | infeasible | invalid | timeout | failed | error | "
                            "worker_died"),
    ("passed", "bool", "solved and verified; in fly mode also flown ok and truth safe, "
                           "reached and stayed"),
    ("verified", "bool", "the independent verifier accepts the plan"),
    ("message", "string", "why, in one line"),
    ("margin_used", "float64", "clearance margin the plan keeps"),
    ("planning_time_s", "float64", "planner wall time"),
    ("flight_duration_s", "float64", "planned time to rest in the target"),
    ("reach_time_s", "float64", "planned time of first entry into the target"),
    ("min_clearance", "float64", "plan's smallest distance to a box (field units)"),
    ("flown_ok", "bool", "the flight completed and its flown verdict holds"),
    ("fly_exit", "int64", "as `ras-mav fly` would exit: 0, 1, 2 (link), 130"),
    ("fly_reason", "string", "the executive's one-line outcome"),
    ("truth_min_clearance_m", "float64", "SITL truth's smallest distance to a box, m"),
    ("truth_reached", "bool", "SITL truth entered the target (position and speed)"),
    ("truth_stayed", "bool", "and never left the target box afterwards"),
    ("settle_depth_m", "float64", "final truth position's depth inside the target box, m"),
    ("max_tracking_error_m", "float64", "executive's largest path error, m"),
    ("tracking_rms_m", "float64", "analysis: horizontal RMS flown - planned, m"),
    ("analysis_ok", "bool", "analysis of the log: flown spec holds"),
    ("stream_rate_hz", "float64", "analysis: achieved setpoint rate"),
    ("stream_gaps", "int64", "analysis: setpoint gaps over 2 periods"),
    ("link_lost", "int64", "analysis: frames lost by sequence gaps"),
    ("flight_time_s", "float64", "vehicle time from stream start to end of stay"),
    ("log_path", "string", "flight log, relative to DIR (null when not kept)"),
    ("attempts", "int64", "worker processes the case needed (2 = one died)"),
    ("wall_s", "float64", "wall time of the case in its worker"),
)
NAMES = tuple(name for name, _, _ in COLUMNS)


def empty_row() -> dict[str, Any]:
    return dict.fromkeys(NAMES)
