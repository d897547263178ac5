"""The parts the flight executive is sequenced over, each with one job.

follower: plan + measured position -> path-following correction (pure).
watchdog: what ends a flight and why (link, mode, tracking, time limits).
topics: the flight's log topics (vehicle state, setpoints, phases, the plan side).
verdict: the one flown verdict, shared by `fly` and `analyze`.
"""
