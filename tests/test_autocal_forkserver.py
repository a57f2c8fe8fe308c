"""The fork server the autocal command starts its nodes from (src/autocal/autocal/forkserver.py): a node forked
from it is the node its executable would have run (its command line, its log, its exit code, its signals), and
no node outlives the server, whatever ends it."""

import os
import signal
import subprocess

import pytest

from autocal import forkserver
from rostest_support import alive, command_line, executable, ros_environment, wait_for


def _parent(pid):
    with open(f"/proc/{pid}/stat") as handle:
        return int(handle.read().rsplit(")", 1)[1].split()[1])


@pytest.fixture
def server():
    made = forkserver.ForkServer(env=ros_environment())
    yield made
    for node in list(made._nodes.values()):
        if node.returncode is None and node._pid is not None and alive(node._pid):
            os.kill(node._pid, signal.SIGKILL)
    made.close()


def _table_node(server, tmp_path, name="fs_table"):
    """A rotary_table node on a port that does not exist: it starts, says so in its log and waits for the port."""
    argv = [str(executable("rotary_table")), "--ros-args", "-r", f"__node:={name}",
            "-p", f"port:={tmp_path / 'no_table'}"]
    log = tmp_path / f"{name}.log"
    node = server.spawn("rotary_table", argv, ros_environment(), log)
    wait_for(lambda: "rotary_table on" in (log.read_text() if log.exists() else "") or node.poll() is not None, 60,
             message=f"the node's first log line in {log}")
    assert node.poll() is None, log.read_text()
    return node, argv, log


def test_a_forked_node_has_its_executables_command_line_log_and_ending(server, tmp_path):
    node, argv, log = _table_node(server, tmp_path)
    assert _parent(node.pid) == server.process.pid
    # ps shows the node as its executable would: tests and operators find a run's nodes by their command lines.
    assert command_line(node.pid).split() == argv
    # Its own session, as the graph's Popen with start_new_session gave it: a terminal's Ctrl-C reaches the
    # command only, which ends its nodes in order.
    assert os.getsid(node.pid) == node.pid
    node.send_signal(signal.SIGINT)
    assert node.wait(20) == 0, log.read_text()
    assert not alive(node.pid)
    # A signal to a node that has ended and been reaped goes nowhere (its pid may be another process's now).
    node.send_signal(signal.SIGKILL)


def test_a_node_refusing_its_configuration_reports_its_exit_code_and_why(server, tmp_path):
    bad = tmp_path / "layout.yaml"
    bad.write_text("frame_bytes: not a number\n")
    log = tmp_path / "imu_bridge.log"
    node = server.spawn("imu_bridge", [str(executable("imu_bridge")), "--ros-args", "-r", "__node:=fs_bridge",
                                       "-p", f"layout_file:={bad}", "-p", f"port:={tmp_path / 'imu'}"],
                        ros_environment(), log)
    assert node.wait(60) == 2, log.read_text()
    assert "layout refused" in log.read_text()


def test_nodes_end_with_the_server_when_it_is_killed(server, tmp_path):
    node, _, log = _table_node(server, tmp_path)
    pid = node.pid
    server.process.kill()
    server.process.wait(10)
    # The parent-death tie: SIGTERM, and the node shuts down as on Ctrl-C.
    wait_for(lambda: not alive(pid), 5.0, message="the node to end within 5 s of its server's SIGKILL")
    assert node.wait(5) == -signal.SIGTERM    # what the command's side knows: the server went, and the tie
    with pytest.raises(forkserver.ForkServerError):
        server.spawn("calib_solver", [str(executable("calib_solver"))], ros_environment(), tmp_path / "late.log")


def test_a_command_that_leaves_without_stopping_its_nodes_leaves_none(server, tmp_path):
    # The end of the server's stdin (the command gone) ends the server at once, and the tie its nodes.
    node, _, log = _table_node(server, tmp_path)
    pid = node.pid
    server.close()
    assert server.process.returncode == 0
    wait_for(lambda: not alive(pid), 5.0, message="the node to end within 5 s of its server's end")


def test_the_autocal_executable_starts_its_server_early_for_calibrate_only(tmp_path):
    # `autocal validate` starts no node: no server either (it would cost the imports of every node).
    procedure = executable("autocal").parents[2] / "share" / "calib_sequencer" / "procedures" / "six_position.yaml"
    probe = ("import sys; from autocal import forkserver; forkserver.start_early(sys.argv[1:]); "
             "server = forkserver.take(); print(server is not None); "
             "server is not None and server.close()")
    for argv, expected in ((["autocal", "validate", str(procedure)], "False"),
                           (["autocal", "calibrate", "--help"], "False"),
                           (["autocal", "calibrate", "--attach"], "False"),
                           (["autocal", "calibrate", "--sim"], "True")):
        done = subprocess.run(["python3", "-c", probe, *argv], env=ros_environment(), capture_output=True,
                              text=True, timeout=60)
        assert done.stdout.strip() == expected, (argv, done.stdout, done.stderr)


def test_a_folder_in_the_working_directory_does_not_shadow_a_nodes_module(tmp_path, monkeypatch):
    # `python -m` puts the working directory first on sys.path; the server is started with -P, as an executable
    # (whose own folder comes first instead) would not see it either.
    shadow = tmp_path / "rotary_table"
    shadow.mkdir()
    (shadow / "__init__.py").write_text("raise ImportError('the working directory shadowed rotary_table')\n")
    monkeypatch.chdir(tmp_path)
    made = forkserver.ForkServer(env=ros_environment())
    node = None
    try:
        node, _, log = _table_node(made, tmp_path, name="fs_cwd_table")
        assert "shadowed" not in log.read_text()
        node.send_signal(signal.SIGINT)
        assert node.wait(20) == 0
    finally:
        if node is not None and node.returncode is None:
            node.kill()
        made.close()
