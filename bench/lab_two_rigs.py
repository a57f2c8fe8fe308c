"""Two simulated rigs at 1,000 frames/s each in one ROS domain (--rig): frames lost on either.

Starts `autocal up --sim --rig rig_a` and `--rig rig_b` (every node of each, the simulator at 2 kHz
internally and 1 kHz frames), subscribes to both rigs' imu/raw_frame in this process and counts, over
--seconds after a warm-up, the frames whose sample counter is missing (on the way from the simulator
through the bridge to here) and the bridges' own lost-frame counts (diagnostics).
Usage: source tools/env.sh; python bench/lab_two_rigs.py [--seconds 60]
"""

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
# Not bench/ itself: its operator_console.py (the console's benchmark) would hide the package of that name.
sys.path = [p for p in sys.path if pathlib.Path(p or ".").resolve() != ROOT / "bench"]
sys.path.insert(0, str(ROOT / "tests"))

import rclpy  # noqa: E402
from calib_interfaces.msg import RawFrame  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from operator_console.frames import FrameReader  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from rostest_support import executable, ros_environment, wait_for  # noqa: E402

RIGS = ("rig_a", "rig_b")


class Tally:
    """Every raw frame counter of each rig, and each bridge's latest diagnostics values."""

    def __init__(self, context):
        self.node = rclpy.create_node("lab_two_rigs_bench", context=context)
        self.counters = {rig: [] for rig in RIGS}
        self.diagnostics = {rig: None for rig in RIGS}
        self.lock = threading.Lock()
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        # Raw: the counter read from the frame's bytes in place (the console's reader), so this process,
        # on the same 2 cores, costs the rigs as little CPU as it can.
        self.readers = {rig: FrameReader() for rig in RIGS}
        for rig in RIGS:
            self.node.create_subscription(RawFrame, f"/{rig}/imu/raw_frame",
                                          lambda data, r=rig: self._frame(r, data), qos, raw=True)
            self.node.create_subscription(DiagnosticArray, f"/{rig}/diagnostics",
                                          lambda msg, r=rig: self._diag(r, msg), 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _frame(self, rig, data):
        counter = self.readers[rig].read(data)[2]
        with self.lock:
            self.counters[rig].append(counter)

    def _diag(self, rig, msg):
        for status in msg.status:
            if status.name == "imu_bridge: sensor link":
                self.diagnostics[rig] = {kv.key: kv.value for kv in status.values}

    def snapshot(self):
        with self.lock:
            return {rig: len(c) for rig, c in self.counters.items()}

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="measuring window")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    with tempfile.TemporaryDirectory(prefix="lab_two_rigs_") as tmp:
        work = pathlib.Path(tmp)
        params = yaml.safe_load((ROOT / "src/autocal/config/rig.yaml").read_text())
        params.setdefault("rig_sim", {"ros__parameters": {}})["ros__parameters"].update(
            internal_rate_hz=2000.0, decimation=2)
        params["imu_bridge"]["ros__parameters"]["rate_hz"] = 1000.0
        (work / "rig.yaml").write_text(yaml.safe_dump(params))
        env = ros_environment()
        logs = {rig: open(work / f"{rig}.log", "w") for rig in RIGS}
        rigs = {rig: subprocess.Popen([str(executable("autocal")), "up", "--sim", "--rig", rig,
                                       "--params", str(work / "rig.yaml")], env=env, stdout=logs[rig],
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
                for rig in RIGS}
        context = rclpy.Context()
        rclpy.init(context=context)
        tally = Tally(context)
        try:
            wait_for(lambda: all(tally.snapshot().values()) and all(tally.diagnostics.values()), 120,
                     message="frames and diagnostics of both rigs")
            time.sleep(5.0)  # warm-up: discovery settled (a benchmark's period, not a synchronisation)
            start = tally.snapshot()
            base = {rig: dict(tally.diagnostics[rig]) for rig in RIGS}
            t0 = time.monotonic()
            time.sleep(args.seconds)  # the measuring window
            elapsed = time.monotonic() - t0
            end = tally.snapshot()
            time.sleep(2.5)  # one more diagnostics period after the window
            final = {rig: dict(tally.diagnostics[rig]) for rig in RIGS}
        finally:
            tally.close()
            rclpy.try_shutdown(context=context)
            for proc in rigs.values():
                proc.send_signal(2)
            for proc in rigs.values():
                try:
                    proc.wait(30)
                except subprocess.TimeoutExpired:
                    proc.kill()
            for log in logs.values():
                log.close()
        for rig in RIGS:
            counters = tally.counters[rig][start[rig]:end[rig]]
            expected = counters[-1] - counters[0] + 1
            missing = expected - len(set(counters))
            bridge_lost = int(final[rig]["lost_frames"]) - int(base[rig]["lost_frames"])
            foreign = sum(1 for a, b in zip(counters, counters[1:]) if b <= a)
            print(f"{rig}: {len(counters)} frames in {elapsed:.1f} s ({len(counters) / elapsed:.1f}/s); "
                  f"missing counters {missing}, bridge lost_frames {bridge_lost}, counter steps back "
                  f"(another rig's frames) {foreign}")
    print(f"load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
