"""Benchmark: from the table/stop service call to AB on the emulator's wire, idle and during a rotate goal.

Run: source tools/env.sh && python bench/rotary_table_stop_latency.py [--idle N] [--rotating N]
"""

import argparse
import os
import pathlib
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from rostest_support import NodeProcess, ros_environment, wait_for  # noqa: E402


def percentile(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def summary(name, values):
    ms = [v * 1000 for v in values]
    print(f"{name:<34} n={len(ms):4d}  p50 {percentile(ms, 50):6.2f} ms  p90 {percentile(ms, 90):6.2f} ms  "
          f"p99 {percentile(ms, 99):6.2f} ms  max {max(ms):6.2f} ms  mean {statistics.mean(ms):6.2f} ms")


def ab_after(emulator, t0, timeout=2.0):
    return wait_for(lambda: next((t for t, c in emulator.commands if c == "AB" and t >= t0), None), timeout,
                    interval=0.001, message="AB on the wire") - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--idle", type=int, default=200, help="stop calls with the table at rest")
    parser.add_argument("--rotating", type=int, default=50, help="stop calls during a rotate goal")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
    os.environ.update({k: v for k, v in ros_environment().items() if k.startswith(("RMW_", "FAST", "ROS_"))})

    import rclpy
    from rclpy.context import Context
    from rig_sim.esp301_server import Esp301Emulator
    from test_rotary_table_node import CONFIG, TableClient

    workdir = tempfile.TemporaryDirectory(prefix="rotary_table_bench_")
    emulator = Esp301Emulator(link_path=pathlib.Path(workdir.name) / "esp301")
    emulator.start()
    node = NodeProcess("rotary_table", ["--ros-args", "--params-file", str(CONFIG), "-p", f"port:={emulator.path}",
                                        "-p", "baud:=19200", "-p", "poll_period_s:=0.1"], log_dir=workdir.name)
    context = Context()
    rclpy.init(context=context)
    client = None
    try:
        client = TableClient(context)
        client.wait_ready()
        status, result = client.run("home")
        assert result.success, result.message
        idle, idle_reply = [], []
        for _ in range(args.idle):
            t0 = time.monotonic()
            response = client.stop()
            idle_reply.append(time.monotonic() - t0)
            assert response.success, response.message
            idle.append(ab_after(emulator, t0))
        rotating, rotating_reply = [], []
        for i in range(args.rotating):
            handle = client.send("rotate", inner_rate=20.0 if i % 2 else -20.0, outer_rate=0.0, duration=0.0)
            wait_for(lambda: any(f.steady for f in client.feedback_of(handle)), 10, message="steady")
            t0 = time.monotonic()
            response = client.stop()
            rotating_reply.append(time.monotonic() - t0)
            assert response.success, response.message
            rotating.append(ab_after(emulator, t0))
            client.result(handle, timeout=10)
        print(f"rotary_table stop latency on {os.cpu_count()} cores (emulator on a pty, node poll period 0.1 s)")
        summary("idle: call -> AB on the wire", idle)
        summary("idle: call -> response", idle_reply)
        summary("rotating: call -> AB on the wire", rotating)
        summary("rotating: call -> response", rotating_reply)
        worst = percentile(idle + rotating, 99) * 1000
        print(f"p99 call -> AB over all {len(idle) + len(rotating)} calls: {worst:.2f} ms "
              f"({'meets' if worst < 50 else 'MISSES'} the 50 ms target)")
    finally:
        if client is not None:
            client.close()
        rclpy.try_shutdown(context=context)
        node.close()
        emulator.stop()
        workdir.cleanup()


if __name__ == "__main__":
    main()
