"""`autocal console`: the graph plus the console from one command, the console alone with --attach, bad options."""

import json
import os
import re
import signal
import subprocess
import urllib.request

from rostest_support import NodeProcess, executable, graph_processes, ros_environment, wait_for


def _state(url):
    try:
        with urllib.request.urlopen(url + "api/state", timeout=5) as response:
            return json.loads(response.read())
    except OSError:
        return None


def _url(proc):
    text = proc.output()
    match = re.search(r"operator console at (http://127\.0\.0\.1:\d+/)", text)
    return match.group(1) if match else None


def _connected(url):
    state = _state(url)
    return state and state["table"] and state["table"]["connected"] and state["link"]["frames"] > 5


def test_console_sim_serves_the_page_for_the_simulated_rig_and_every_node_ends_with_it(tmp_path):
    proc = NodeProcess("autocal", ["console", "--sim", "--http-port", "0", "--out", str(tmp_path / "runs")],
                       env=ros_environment(), log_dir=tmp_path)
    try:
        url = wait_for(lambda: _url(proc), 60, message="the console's URL", processes=[proc])
        wait_for(lambda: _connected(url), 60, message="the table and frames in /api/state", processes=[proc])
        with urllib.request.urlopen(url, timeout=5) as response:
            assert b">STOP</button>" in response.read()
        nodes, servers = graph_processes(proc.pid)
        assert sorted(nodes.values()) == ["calib_sequencer", "calib_solver", "imu_bridge", "operator_console",
                                          "rig_sim", "rotary_table"], nodes
        proc.process.send_signal(signal.SIGTERM)
        proc.process.wait(30)
        wait_for(lambda: not any(os.path.exists(f"/proc/{pid}") for pid in [*nodes, *servers]), 10,
                 message="every node of the graph and its fork servers ended")
    finally:
        proc.close()


def test_console_attach_adds_only_the_console_to_a_running_graph(tmp_path):
    up = NodeProcess("autocal", ["up", "--sim"], env=ros_environment(), log_dir=tmp_path)
    console = None
    try:
        wait_for(lambda: "graph running" in up.output(), 60, message="autocal up", processes=[up])
        console = NodeProcess("autocal", ["console", "--attach", "--http-port", "0", "--out", str(tmp_path / "runs")],
                              env=ros_environment(), log_dir=tmp_path)
        url = wait_for(lambda: _url(console), 60, message="the console's URL", processes=[console, up])
        wait_for(lambda: _connected(url), 60, message="the running graph's table in /api/state",
                 processes=[console, up])
        assert list(graph_processes(console.pid)[0].values()) == ["operator_console"]   # the console node only
        console.process.send_signal(signal.SIGTERM)
        console.process.wait(30)
        assert up.alive()
    finally:
        if console is not None:
            console.close()
        up.close()


def test_a_bad_http_port_is_one_line_and_exit_2(tmp_path):
    result = subprocess.run([str(executable("autocal")), "console", "--sim", "--http-port", "70000"],
                            env=ros_environment(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "--http-port 70000" in result.stderr
