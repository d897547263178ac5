"""The flight's parts on their own, no flight: path follower, watchdog, offboard scheduling,
vehicle clock mapping, the go-to-start trajectory and the clocks they wait on."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from ras_mav.clock import ManualClock, WallClock
from ras_mav.errors import LinkError
from ras_mav.flight.follower import FollowerGains, PathFollower
from ras_mav.flight.watchdog import MIN_PHASE_WALL_S, Abort, Observation, Watchdog
from ras_mav.link import schedule
from ras_mav.link.vehicle_clock import VehicleClock
from ras_mav.setpoints import SetpointStream


def _east_line(rate_hz: float = 50.0, duration_s: float = 4.0) -> SetpointStream:
    """1 m/s east along N = 0 for duration_s."""
    t = np.arange(int(duration_s * rate_hz) + 1) / rate_hz
    pos = np.column_stack([np.zeros_like(t), t, np.full_like(t, -2.0)])
    vel = np.tile([0.0, 1.0, 0.0], (len(t), 1))
    return SetpointStream(t, pos, vel, np.zeros_like(pos), rate_hz=rate_hz)


# -- path follower ----------------------------------------------------------------------
def test_follower_steers_back_onto_the_path_not_to_where_the_plan_is_by_now():
    """a late vehicle on the path gets no correction; one beside it is pulled sideways."""
    f = PathFollower(_east_line())
    late_on_path = np.array([0.0, 1.5, -2.0])  # the plan is at E = 2.0 by t = 2 s
    assert np.allclose(f.path_error(2.0, late_on_path), 0.0)
    assert f.track_error_m(2.0, late_on_path) == pytest.approx(0.5)
    beside = np.array([0.2, 2.0, -1.0])
    err = f.path_error(2.0, beside)
    assert err == pytest.approx([-0.2, 0.0, 0.0])  # horizontal only, towards the path


def test_follower_pi_integrates_once_per_measurement_and_clips():
    g = FollowerGains()
    f = PathFollower(_east_line(), g)
    pos = np.array([0.2, 1.0, -2.0])
    first = f.correction(1.0, pos)
    assert first == pytest.approx([-g.kp * 0.2, 0.0, 0.0])  # no integral yet
    again = f.correction(1.0, pos)  # the same measurement: the integral does not move
    assert again == pytest.approx(first)
    later = f.correction(1.5, pos + [0.0, 0.5, 0.0])
    assert later[0] == pytest.approx(-g.kp * 0.2 - g.ki_per_s * 0.2 * 0.5)
    far = PathFollower(_east_line(), g)
    for k in range(200):
        c = far.correction(0.02 * k, np.array([3.0, 0.02 * k, -2.0]))
    assert abs(c[0]) == pytest.approx(g.max_m) and np.all(np.abs(c) <= g.max_m)


def test_follower_before_the_stream_falls_back_to_the_planned_point():
    f = PathFollower(_east_line())
    err = f.path_error(-5.0, np.array([0.0, 1.0, -2.0]))  # window before the first setpoint
    assert err == pytest.approx([0.0, -1.0, 0.0])


# -- watchdog ---------------------------------------------------------------------------
def _dog(clock: ManualClock, obs: list[Observation], ticks: list[float]) -> Watchdog:
    return Watchdog(clock, lambda track: obs[0], "OFFBOARD", 0.3,
                    tick=lambda: ticks.append(clock.monotonic_s()))


def test_watchdog_reasons_in_order_link_mode_tracking():
    dog = Watchdog(ManualClock(), lambda track: Observation(0.0, "", 1.0), "OFFBOARD", 0.3)
    assert dog.loss_s(10.0) == pytest.approx(0.3) and dog.loss_s(1.0) == pytest.approx(1.5)
    assert "link lost" in dog.reason(Observation(0.31, "OFFBOARD", 10.0), "stream")
    assert dog.reason(Observation(0.1, "POSCTL", 10.0), "goto") is None  # not yet offboard
    dog.in_offboard = True
    assert dog.reason(Observation(0.1, "POSCTL", 10.0), "goto") == \
        "vehicle left OFFBOARD (now POSCTL) during goto"
    assert dog.reason(Observation(0.1, "", 10.0), "goto") is None  # no heartbeat yet
    assert dog.reason(Observation(0.1, "OFFBOARD", 10.0, 0.29), "stream") is None
    assert "tracking error 0.31 m" in dog.reason(Observation(0.1, "OFFBOARD", 10.0, 0.31), "x")
    assert dog.max_track_error_m == pytest.approx(0.31)


def test_watchdog_watch_times_out_on_its_clock_and_ticks():
    clock, ticks = ManualClock(), []
    obs = [Observation(0.0, "OFFBOARD", 1.0)]
    dog = _dog(clock, obs, ticks)
    with pytest.raises(Abort, match="takeoff: not done within 40 s"):
        dog.watch(lambda: False, 4.0, "takeoff", label_s=40.0)
    assert clock.monotonic_s() == pytest.approx(4.0, abs=0.02)
    assert len(ticks) == pytest.approx(8, abs=1)  # every 0.5 s
    start = clock.monotonic_s()
    dog.watch(lambda: False, 0.1, "land", strict=False)  # never shorter than 2 s
    assert clock.monotonic_s() - start == pytest.approx(MIN_PHASE_WALL_S, abs=0.02)
    n = [0]

    def done() -> bool:
        n[0] += 1
        return n[0] > 3
    dog.watch(done, 10.0, "goto")
    obs[0] = Observation(5.0, "OFFBOARD", 1.0)
    with pytest.raises(Abort, match="link lost: nothing received for 5.0 s during stay"):
        dog.watch(lambda: False, 10.0, "stay")


# -- offboard scheduling ----------------------------------------------------------------
def test_schedule_waits_sends_and_skips_late_setpoints():
    period = 0.02
    step = schedule.next_step(10.05, 10.0, 1.0, period, last=False)
    assert step.action is schedule.Action.WAIT and step.sleep_s == pytest.approx(schedule.POLL_S)
    assert not step.then_send  # look again after the poll
    step = schedule.next_step(10.004, 10.0, 1.0, period, last=False)
    assert step.action is schedule.Action.WAIT and step.sleep_s == pytest.approx(0.004)
    assert step.then_send  # due within the poll: sleep to it and send
    assert schedule.next_step(10.0, 10.0, 1.0, period, False).action is schedule.Action.SEND
    assert schedule.next_step(10.0, 10.039, 1.0, period, False).action is schedule.Action.SEND
    assert schedule.next_step(10.0, 10.041, 1.0, period, False).action is schedule.Action.SKIP
    # lateness is judged in vehicle seconds: at speed 10, 4.1 ms of ground time is 41 ms
    assert schedule.next_step(10.0, 10.0041, 10.0, period, False).action is schedule.Action.SKIP
    assert schedule.next_step(10.0, 12.0, 1.0, period, last=True).action is schedule.Action.SEND


# -- vehicle clock mapping --------------------------------------------------------------
def test_vehicle_clock_offset_is_the_least_delayed_sample_and_rate_is_fitted():
    clock = ManualClock(100.0)
    vc = VehicleClock(clock=clock)
    with pytest.raises(LinkError):
        vc.offset()
    assert not vc.ready and vc.rate == 1.0
    delays = [0.03, 0.001, 0.02, 0.05]  # ground receive time = send time + delay
    for k in range(40):
        vehicle_s = 5.0 + 0.2 * k  # speed 2: 0.1 s of ground time per 0.2 s of vehicle
        vc.add(100.0 + 0.1 * k + delays[k % 4], vehicle_s)
    assert vc.ready and vc.rate == pytest.approx(2.0, rel=0.02)
    rate = vc.rate
    # the offset comes from the least-delayed sample (1 ms), not the average
    best = max(5.0 + 0.2 * k - rate * (100.0 + 0.1 * k + delays[k % 4]) for k in range(40))
    assert vc.offset() == pytest.approx(best)
    clock.advance(4.0)
    assert vc.now() == pytest.approx(vc.vehicle_at(104.0))
    assert vc.mono_at(vc.vehicle_at(103.3)) == pytest.approx(103.3)
    assert VehicleClock(10.0, clock).wall_s(40.0) == pytest.approx(4.0)


def test_vehicle_clock_given_rate_and_reboot():
    vc = VehicleClock(rate=10.0, clock=ManualClock())
    vc.add(0.0, 50.0)
    vc.add(0.1, 51.0)
    assert vc.rate == 10.0 and vc.vehicle_at(0.2) == pytest.approx(52.0)
    vc.add(0.2, 0.5)  # vehicle time jumped back: a reboot, the old samples are gone
    assert not vc.ready and vc.vehicle_at(0.3) == pytest.approx(1.5)


# -- trajectory helpers and clocks ------------------------------------------------------
def test_clocks_wait_and_sleep():
    manual = ManualClock(1.0)
    event = threading.Event()
    assert not manual.wait(event, 0.5) and manual.monotonic_s() == pytest.approx(1.5)
    event.set()
    assert manual.wait(event, 0.5) and manual.monotonic_s() == pytest.approx(1.5)
    manual.sleep_until(1.2)
    assert manual.monotonic_s() == pytest.approx(1.5)
    wall = WallClock()
    t0 = wall.monotonic_s()
    wall.sleep_until(t0 + 0.005)
    assert wall.monotonic_s() >= t0 + 0.005
    assert wall.wait(event, 1.0)
