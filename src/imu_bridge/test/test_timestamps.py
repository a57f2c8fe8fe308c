"""The sample clock: stamps follow the send times without the serial jitter and without drift over hours."""

import numpy as np
import pytest

from imu_bridge.timestamps import SampleClock


def simulate(rate_hz, seconds, drift_ppm, seed, start=1.7e9, burst_every=200):
    """True send times of a unit whose crystal is off by drift_ppm, and receive times with buffering delays."""
    rng = np.random.default_rng(seed)
    n = int(rate_hz * seconds)
    send = start + np.arange(n) / rate_hz * (1 + drift_ppm * 1e-6)
    delay = 0.001 + rng.exponential(0.002, n)
    # Now and then the host reads late: a burst of frames arrives at once, up to 40 ms late.
    for k in range(0, n, burst_every):
        late = rng.uniform(0.0, 0.04)
        delay[k:k + 5] = np.maximum(delay[k:k + 5], late - np.arange(5) / rate_hz)
    return send, np.maximum.accumulate(send + delay)  # a burst arrives at once, in order


@pytest.mark.parametrize("drift_ppm", [-80.0, 0.0, 120.0])
def test_four_hours_at_50_hz_no_jitter_no_drift(drift_ppm):
    send, receive = simulate(50, 4 * 3600, drift_ppm, seed=1)
    clock = SampleClock(50)
    stamps = np.array([clock.stamp(c, t) for c, t in enumerate(receive.tolist())])
    error = stamps - send - 0.001  # the smallest delay is the part no clock can see
    settled = error[50 * 60:]
    assert np.all(np.diff(stamps) > 0)
    assert np.all(stamps <= receive + 1e-4) and np.all(stamps[50 * 10:] <= receive[50 * 10:])
    # Raw receive times jitter by milliseconds (and 40 ms in bursts); the stamps by far less.
    assert np.std(receive - send) > 0.002
    assert np.max(np.abs(error[50 * 2:])) < 0.003
    assert np.max(np.abs(settled)) < 0.0003, np.max(np.abs(settled))
    assert np.std(np.diff(stamps[50 * 60:])) < 2e-6
    # no drift: the last hour is as good as the first
    assert abs(np.mean(settled[-50 * 3600:]) - np.mean(settled[:50 * 3600])) < 0.0002
    assert clock.period == pytest.approx((1 + drift_ppm * 1e-6) / 50, rel=5e-6)


def test_a_rate_other_than_the_layouts_is_learned():
    send, receive = simulate(1000, 120, 30.0, seed=2, burst_every=2000)
    clock = SampleClock(50)  # layout says 50 Hz, the unit runs at 1 kHz
    stamps = np.array([clock.stamp(c, t) for c, t in enumerate(receive.tolist())])
    error = stamps[1000 * 5:] - send[1000 * 5:] - 0.001
    assert np.max(np.abs(error)) < 0.0005 and np.all(np.diff(stamps) > 0)


def test_counter_gaps_keep_the_time_line_and_a_restart_resets_it():
    send, receive = simulate(50, 60, 0.0, seed=3)
    clock = SampleClock(50)
    keep = np.ones(len(send), bool)
    keep[1000:1100] = False  # 2 s of frames lost
    for c in np.flatnonzero(keep):
        s = clock.stamp(int(c), float(receive[c]))
        if c > 1100:
            assert abs(s - send[c] - 0.001) < 0.002
    s = clock.stamp(0, float(receive[-1]) + 0.02)
    assert clock.resets == 1 and s == float(receive[-1]) + 0.02


def test_a_host_that_falls_behind_for_a_minute_does_not_drag_the_stamps():
    # Seen with the simulated rig on a starved machine: every frame later than the one before, by up to 10 s
    # after a minute, then the backlog read at once. The old clock's period followed the delay (1.2 % off)
    # and its line jumped with it: stamps seconds late during the lateness and still 1.2 s off three minutes on.
    rate = 50
    send, receive = simulate(rate, 300, 0.0, seed=5, burst_every=10 ** 9)
    t = send - send[0]
    behind = np.where(t < 60, 0.0, np.where(t < 120, (t - 60) / 6.0, np.maximum(0.0, 10.0 - (t - 120) * 0.9)))
    receive = np.maximum.accumulate(receive + behind)
    clock = SampleClock(rate)
    stamps = np.array([clock.stamp(c, r) for c, r in enumerate(receive.tolist())])
    error = stamps - send - 0.001
    assert np.max(np.abs(error[rate * 10:])) < 0.05, np.max(np.abs(error[rate * 10:]))
    assert np.max(np.abs(error[rate * 150:])) < 0.005
    assert np.all(np.diff(stamps) > 0) and np.all(stamps <= receive + 1e-4)
    assert clock.period == pytest.approx(1 / rate, rel=5e-5)
    assert clock.late_arrivals > rate * 60  # the late frames were counted, not learned from


def test_a_delay_that_persists_beyond_the_window_moves_the_line_up():
    rate = 50
    send, receive = simulate(rate, 400, 0.0, seed=6, burst_every=10 ** 9)
    receive = receive + np.where(send - send[0] < 60, 0.0, 2.0)   # from 60 s on, every frame 2 s later
    clock = SampleClock(rate)
    stamps = np.array([clock.stamp(c, r) for c, r in enumerate(receive.tolist())])
    error = stamps - send - 0.001
    assert np.max(np.abs(error[rate * 10:rate * 150])) < 0.005    # the window still holds the early blocks
    assert np.max(np.abs(error[rate * 200:] - 2.0)) < 0.005       # the line has followed the delay
    assert np.all(np.diff(stamps) > 0) and np.all(stamps <= receive + 1e-4)
