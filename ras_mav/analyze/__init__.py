"""Post-flight analysis of MCAP flight logs: spec verdict, metrics, reports, exports, replay."""
