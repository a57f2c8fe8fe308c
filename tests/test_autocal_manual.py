"""The operator's manual controls: `autocal up --sim`, then `autocal table ...` and `autocal live` against it."""

import os
import signal
import subprocess
import threading

import pytest

from rostest_support import executable, free_domain, ros_environment, wait_for


def autocal(*args, timeout=120):
    return subprocess.run([str(executable("autocal")), *map(str, args)], env=ros_environment(),
                          capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


@pytest.fixture
def graph():
    """`autocal up --sim` in the background until the test ends (then Ctrl-C, as an operator would)."""
    proc = subprocess.Popen([str(executable("autocal")), "up", "--sim"], env=ros_environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(line.rstrip() for line in proc.stdout), daemon=True)
    reader.start()
    try:
        wait_for(lambda: any("graph running" in line for line in lines) or proc.poll() is not None, 60,
                 message="the graph to come up")
        assert proc.poll() is None, "\n".join(lines)
        # The table node reports a connected controller before the test drives it.
        wait_for(lambda: "connected True" in autocal("table", "state").stdout, 60, interval=0.5,
                 message="the table to report connected")
        yield proc, lines
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)


def test_table_commands_drive_the_simulated_table(graph):
    done = autocal("table", "home")
    assert done.returncode == 0, done.stdout + done.stderr
    done = autocal("table", "move", 10, -20, "--speed", 20)
    assert done.returncode == 0 and "move_to: done" in done.stdout, done.stdout + done.stderr
    state = autocal("table", "state").stdout
    assert "inner   10.0000 deg" in state and "outer  -20.0000 deg" in state, state
    done = autocal("table", "rotate", 5, 0, "--time", 1)
    assert done.returncode == 0 and "rotate: done" in done.stdout, done.stdout + done.stderr
    done = autocal("table", "stop")
    assert done.returncode == 0, done.stdout + done.stderr


def test_table_refuses_a_move_beyond_the_limits(graph):
    done = autocal("table", "move", 500, 0)
    assert done.returncode != 0
    assert "Traceback" not in done.stderr
    assert "500" in done.stdout + done.stderr


def test_live_prints_the_fields_marked_show(graph):
    done = autocal("live", "--frames", 3)
    assert done.returncode == 0, done.stderr
    header, *rows = done.stdout.strip().splitlines()
    assert header.split() == ["counter", "gyro1.rate", "gyro2.rate", "gyro3.rate", "gyro4.rate",
                              "acc1.x", "acc1.y", "acc1.z"]
    assert len(rows) == 3
    counters = [int(row.split()[0]) for row in rows]
    assert counters == sorted(counters) and len(set(counters)) == 3
    # At rest at (0, 0), acc1 (mounted straight) reads about +1 g on z.
    assert all(0.9 < float(row.split()[-1]) < 1.1 for row in rows)


def test_manual_controls_without_a_graph_say_what_is_missing():
    env = ros_environment()
    env["ROS_DOMAIN_ID"] = str(free_domain())   # a domain nobody uses
    done = subprocess.run([str(executable("autocal")), "table", "state"], env=env, capture_output=True, text=True,
                          timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and "rotary_table" in done.stderr and "Traceback" not in done.stderr
