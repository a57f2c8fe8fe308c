"""CPU use and achieved frame rate of the rig_sim executable at 500 Hz / 50 Hz and at 2 kHz / 1 kHz.

Runs the real node (as `ros2 run rig_sim rig_sim` would) with the table turning, reads the sensor
stream over its pty in this process, and samples the node's CPU time from /proc.
Usage: source tools/env.sh; python bench/rig_sim_cpu.py [--seconds 20]
"""

import argparse
import os
import pathlib
import struct
import sys
import tempfile
import threading
import time

import serial

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from rostest_support import NodeProcess, free_domain, ros_environment, wait_for  # noqa: E402

CASES = (("500 Hz internal / 50 Hz frames", 500.0, 10), ("2 kHz internal / 1 kHz frames", 2000.0, 2))
HEADER = b"\xff" * 8 + b"SCC4"
FRAME = 120


def cpu_seconds(pid):
    """utime + stime of a process and its threads, in seconds."""
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Counter:
    """Reads the stream and keeps the sample counter of each whole frame with its arrival time."""

    def __init__(self, path):
        self.port = serial.Serial(path, 921600, timeout=0.05)
        self.frames = []  # (time, counter)
        self._run = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        buffer = b""
        while self._run:
            buffer += self.port.read(65536)
            now = time.monotonic()
            pos = buffer.find(HEADER)
            while pos >= 0 and len(buffer) - pos >= FRAME:
                counter = struct.unpack_from("<f", buffer, pos + len(HEADER))[0]
                self.frames.append((now, int(counter)))
                pos = buffer.find(HEADER, pos + FRAME)
            buffer = buffer[pos:] if pos >= 0 else buffer[-len(HEADER):]

    def window(self, start, end):
        return [c for t, c in self.frames if start <= t <= end]

    def close(self):
        self._run = False
        self._thread.join(2)
        self.port.close()


def run_case(label, rate, decimation, seconds, work):
    params = work / f"params_{int(rate)}.yaml"
    table, imu = work / f"table_{int(rate)}", work / f"imu_{int(rate)}"
    params.write_text(
        "rig_sim:\n  ros__parameters:\n"
        f"    table_link: {table}\n    imu_link: {imu}\n    truth_file: {work / 'truth.yaml'}\n"
        f"    internal_rate_hz: {rate}\n    decimation: {decimation}\n    seed: 1\n")
    env = ros_environment(domain_id=free_domain())
    node = NodeProcess("rig_sim", ["--ros-args", "--params-file", params], env=env, log_dir=work)
    reader = None
    try:
        wait_for(lambda: table.exists() and imu.exists() or not node.alive(), 60, message="rig_sim links")
        if not node.alive():
            raise SystemExit(f"rig_sim ended:\n{node.output()}")
        reader = Counter(str(imu))
        with serial.Serial(str(table), 19200, rtscts=True, timeout=0.5) as port:
            port.write(b"0MO;1VA20;1MV+;2VA5;2PA30\r")  # the table turns: the physics is not static
            time.sleep(2.0)  # warm-up (a benchmark measures over a period; nothing is synchronised on it)
            t0, cpu0 = time.monotonic(), cpu_seconds(node.pid)
            polls = 0
            while time.monotonic() - t0 < seconds:  # poll the table like the rotary_table node (10 Hz)
                port.write(b"1TP;2TP\r")
                port.read_until(b"\r\n")
                polls += 1
                time.sleep(0.1)
            t1, cpu1 = time.monotonic(), cpu_seconds(node.pid)
            port.write(b"AB\r")
        counters = reader.window(t0, t1)
        elapsed = t1 - t0
        nominal = rate / decimation
        span = (counters[-1] - counters[0]) / elapsed if len(counters) > 1 else 0.0
        print(f"{label}: CPU {100 * (cpu1 - cpu0) / elapsed:.1f}% of one core over {elapsed:.1f} s; "
              f"frames generated {span:.1f}/s (nominal {nominal:g}/s), received whole "
              f"{len(counters) / elapsed:.1f}/s, {polls} table polls")
    finally:
        if reader:
            reader.close()
        node.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="measuring window per case")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    with tempfile.TemporaryDirectory(prefix="rig_sim_bench_") as work:
        for label, rate, decimation in CASES:
            run_case(label, rate, decimation, args.seconds, pathlib.Path(work))
    print(f"load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
