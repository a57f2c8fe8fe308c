"""The imu_bridge node end to end over a pseudo-terminal: frames lost, the node's CPU, latency last byte -> message.

Run inside the workspace environment (source tools/env.sh): it starts the installed node as `ros2 run`
would, writes SCC4 frames into a pty at --rate for --seconds and subscribes to everything it publishes.
Latency: from the write of a frame's last byte to the arrival of its imu/raw_frame (the bridge's last
message of a frame) in this process.
"""

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import rclpy  # noqa: E402
from calib_interfaces.msg import RawFrame  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Imu, Temperature  # noqa: E402

from imu_bridge.decoder import encode_frames  # noqa: E402
from autocal_core.layout import load_layout  # noqa: E402
from imu_bridge.testing import PseudoTerminal  # noqa: E402
from rostest_support import NodeProcess, ros_environment, wait_for  # noqa: E402


def cpu_seconds(pid):
    """User + system CPU time of a process so far, s."""
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Subscriber:
    """Raw frames deserialised (counter, arrival time) and diagnostics; with everything, also the other
    topics, counted (without deserialising, as a recorder takes them)."""

    def __init__(self, context, layout, everything, raw_frames=True, namespace="/"):
        self.node = rclpy.create_node("imu_bridge_bench", context=context, namespace=namespace)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.arrivals = {}  # counter -> wall time the raw frame arrived here
        self.read_at = {}  # counter -> wall time the bridge read the frame's last byte (receive_stamp)
        self.periods = []  # the bridge's diagnostics values, one per period
        self.counts = {}
        self.diagnostics = None
        if raw_frames:
            self.node.create_subscription(RawFrame, "imu/raw_frame", self._raw, qos)
            self.node.create_subscription(DiagnosticArray, "diagnostics", self._diag, 10)
        topics = [(Imu, f"imu/{name}/data_raw") for name in layout.imus]
        topics += [(Temperature, f"imu/temperature/{token}") for token in layout.temperature_names().values()]
        topics = topics if everything else []
        for kind, topic in topics:
            self.counts[topic] = 0
            self.node.create_subscription(kind, topic, lambda msg, t=topic: self._count(t), qos, raw=True)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _raw(self, msg):
        self.arrivals[msg.sample_counter] = time.time()
        self.read_at[msg.sample_counter] = msg.receive_stamp.sec + msg.receive_stamp.nanosec * 1e-9

    def _count(self, topic):
        self.counts[topic] += 1

    def _diag(self, msg):
        for status in msg.status:
            if status.name == "imu_bridge: sensor link":
                self.diagnostics = {kv.key: kv.value for kv in status.values}
                self.periods.append(self.diagnostics)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


def sink(seconds, namespace):
    """A second process taking every Imu and Temperature message, so that the node has all its readers."""
    context = rclpy.Context()
    rclpy.init(context=context)
    layout = load_layout(ROOT / "src/autocal_core/layouts/scc4.yaml")
    subscriber = Subscriber(context, layout, everything=True, raw_frames=False, namespace=namespace)
    time.sleep(seconds)  # a benchmark's fixed duration (ended early by the bench), not a synchronisation
    subscriber.close()
    rclpy.try_shutdown(context=context)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="frames per second")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--only-raw-frame", action="store_true",
                        help="subscribe to imu/raw_frame only (default: every topic, as a recorder would)")
    parser.add_argument("--robot", action="store_true",
                        help="the bridge as in a robot's graph: namespace /robot, every reader under it")
    parser.add_argument("--reader-priority", type=int, default=0,
                        help="the bridge's reader_priority (1-99: SCHED_FIFO for its reading thread; default 0)")
    parser.add_argument("--sink", type=float, default=0.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    namespace = "/robot" if args.robot else "/"
    if args.sink:
        return sink(args.sink, namespace)
    layout = load_layout(ROOT / "src/autocal_core/layouts/scc4.yaml")
    total = int(args.rate * args.seconds)
    warmup = int(args.rate * 30)
    rng = np.random.default_rng(0)
    values = rng.normal(scale=0.5, size=(warmup + total, len(layout.fields))).astype(np.float32)
    data = encode_frames(layout, np.arange(warmup + total), values)
    frames = [data[i * layout.frame_length:(i + 1) * layout.frame_length] for i in range(warmup + total)]

    context = rclpy.Context()
    rclpy.init(context=context)
    with tempfile.TemporaryDirectory() as tmp, PseudoTerminal(pathlib.Path(tmp) / "imu") as pty:
        bridge = NodeProcess("imu_bridge", ["--ros-args", "--params-file",
                                            str(ROOT / "install/imu_bridge/share/imu_bridge/config/imu_bridge.yaml"),
                                            "-p", f"port:={pty.path}", "-p", f"rate_hz:={args.rate}",
                                            "-p", f"reader_priority:={args.reader_priority}",
                                            *(["-r", f"__ns:={namespace}"] if args.robot else [])],
                             env=ros_environment(), log_dir=tmp)
        subscriber = Subscriber(context, layout, everything=False, namespace=namespace)
        others = None
        if not args.only_raw_frame:
            others = subprocess.Popen([sys.executable, __file__, "--sink", str(args.seconds + 40),
                                       *(["--robot"] if args.robot else [])], env=ros_environment())
        written = np.zeros(warmup + total)
        try:
            # Warm-up: until frames flow end to end (discovery, port open), not measured.
            i = 0
            deadline = time.monotonic() + 25
            while not subscriber.arrivals and time.monotonic() < deadline:
                pty.write(frames[i])
                i += 1
                time.sleep(1.0 / args.rate)
            if others is not None:
                # the sink's readers must be matched before measuring: two more seconds of frames
                for _ in range(int(2 * args.rate)):
                    pty.write(frames[i])
                    i += 1
                    time.sleep(1.0 / args.rate)
            if not subscriber.arrivals:
                raise SystemExit(f"no frame came through within 30 s:\n{bridge.output()}")
            wait_for(lambda: subscriber.diagnostics, 10, message="diagnostics")
            base = dict(subscriber.diagnostics)
            periods_before = len(subscriber.periods)
            # The measured run: counters continue from the warm-up, one frame per period on a fixed grid.
            first = i
            cpu0, wall0 = cpu_seconds(bridge.pid), time.monotonic()
            start = time.perf_counter()
            for k in range(total):
                due = start + k / args.rate
                delay = due - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                pty.write(frames[first + k])
                written[first + k] = time.time()
            last = first + total - 1
            wait_for(lambda: last in subscriber.arrivals, 20, message="the last frame")
            cpu1, wall1 = cpu_seconds(bridge.pid), time.monotonic()
            wait_for(lambda: int(subscriber.diagnostics["frames"]) >= int(base["frames"]) + total, 10,
                     message="diagnostics counting every frame")
            diag = dict(subscriber.diagnostics)
        finally:
            subscriber.close()
            bridge.close()
            if others is not None:
                others.terminate()
                others.wait(20)
            rclpy.try_shutdown(context=context)
    measured = [c for c in range(first, first + total) if c in subscriber.arrivals]
    latency = np.array([subscriber.arrivals[c] - written[c] for c in measured]) * 1e3
    read_delay = np.array([subscriber.read_at[c] - written[c] for c in measured]) * 1e3
    periods = [p for p in subscriber.periods[periods_before + 1:] if "latency_ms_p99" in p]
    send_span = written[first + total - 1] - written[first]
    print(f"imu_bridge node{' in namespace /robot' if args.robot else ''}, load average "
          f"{os.getloadavg()[0]:.2f}, SCC4 frames over a pty at {args.rate:.0f} frames/s for {args.seconds:.0f} s "
          f"({total} frames; achieved write rate {(total - 1) / send_span:.1f} frames/s)")
    print(f"  reading thread: {diag.get('reader_scheduling', '?')}")
    print(f"  raw frames received: {len(measured)} of {total}")
    print(f"  bridge counts during the run: lost {int(diag['lost_frames']) - int(base['lost_frames'])}, "
          f"rejected {int(diag['rejected_frames']) - int(base['rejected_frames'])}, "
          f"resyncs {int(diag['resyncs']) - int(base['resyncs'])}")
    print(f"  node CPU: {100 * (cpu1 - cpu0) / (wall1 - wall0):.1f} % of one core")
    print(f"  latency last byte written -> imu/raw_frame here: median {np.median(latency):.2f} ms, "
          f"p99 {np.percentile(latency, 99):.2f} ms, max {latency.max():.2f} ms")
    print(f"    of which written -> read by the bridge: median {np.median(read_delay):.2f} ms, "
          f"p99 {np.percentile(read_delay, 99):.2f} ms")
    if periods:
        medians = [float(p["latency_ms_median"]) for p in periods]
        p99s = [float(p["latency_ms_p99"]) for p in periods]
        print(f"  in the bridge, read -> last message published (its diagnostics, {len(periods)} periods of 1 s): "
              f"median of medians {np.median(medians):.2f} ms, median p99 {np.median(p99s):.2f} ms, "
              f"worst p99 {max(p99s):.2f} ms")
    if not args.only_raw_frame:
        print(f"  Imu and Temperature topics had a reader in another process (12 topics)")


if __name__ == "__main__":
    main()
