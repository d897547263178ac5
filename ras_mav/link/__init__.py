"""The MAVLink link behind intent facades; every message ras-mav sends goes through here.

transport (Link: the facade over wire, codec, send and receive; frame: MavFrame), action
(commands), offboard (the setpoint sender) with schedule (when setpoint k goes out),
telemetry (the latest state) with vehicle_clock (time_boot_ms -> ground time), heartbeat
(the ground's own), signing, lockstep (the lockstep reader loop).
"""
