"""The bridge's sample clock when the host falls behind: a synthesised 50 Hz trace whose frames arrive later and
later for a minute (up to 10 s), then are read back at once; prints the stamps' error per phase.

    python bench/imu_bridge_sample_clock.py [--behind S] [--seed N]
"""

import argparse

import numpy as np

from imu_bridge.timestamps import SampleClock


def trace(rate, seconds, behind, seed):
    """(send times, receive times): 1 ms + exponential(2 ms) delays, and from 60 s to 120 s a lateness growing
    to `behind` s, caught up at 0.9 s per s after it."""
    rng = np.random.default_rng(seed)
    send = 1.7e9 + np.arange(int(rate * seconds)) / rate
    t = send - send[0]
    late = np.where(t < 60, 0.0, np.where(t < 120, (t - 60) * behind / 60.0, np.maximum(0.0, behind - (t - 120) * 0.9)))
    return send, np.maximum.accumulate(send + 0.001 + rng.exponential(0.002, len(send)) + late)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--behind", type=float, default=10.0, help="the largest lateness, s (default 10)")
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args()
    rate = 50
    send, receive = trace(rate, 300, args.behind, args.seed)
    clock = SampleClock(rate)
    stamps = np.array([clock.stamp(c, r) for c, r in enumerate(receive.tolist())])
    error = stamps - send - 0.001   # the smallest delay is the part no clock can see
    for name, a, b in (("before (10-60 s)", 10, 60), ("falling behind (60-120 s)", 60, 120),
                       ("catching up (120-135 s)", 120, 135), ("after (135-300 s)", 135, 300)):
        part = np.abs(error[a * rate:b * rate])
        print(f"{name:28s} stamp error: max {1e3 * part.max():9.2f} ms, median {1e3 * np.median(part):9.2f} ms")
    print(f"period {clock.period * rate:.7f} x nominal; late arrivals {getattr(clock, 'late_arrivals', 'not counted')}; "
          f"stamps increasing: {bool(np.all(np.diff(stamps) > 0))}, never after arrival: "
          f"{bool(np.all(stamps <= receive + 1e-4))}")


if __name__ == "__main__":
    main()
