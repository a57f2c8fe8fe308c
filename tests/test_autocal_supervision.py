"""No node outlives the autocal command: SIGKILL of `autocal calibrate` mid-rotation ends every node it
started (and the fork server they were started from) within 2 s, and the table node stops the table (AB) on its
way out.

The rig here is the test's own (both emulators in this process, as the hardware would be), so the
emulator's wire is read after every node has gone and nothing but the test can hide the AB.
"""

import os
import signal
import subprocess
import sys
import time

from rig_sim.rig import RigOptions, SimulatedRig
from rostest_support import ROOT, alive, executable, graph_processes, ros_environment, wait_for

SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"


def _rotating(emu):
    """True while an axis turns at a constant, non-zero rate (a ROTATE step, not a move)."""
    for axis in (1, 2):
        _, velocity, acceleration = emu.axis_motion(axis)
        if abs(velocity) > 5.0 and abs(acceleration) < 1e-9:
            return True
    return False


def test_sigkill_of_calibrate_mid_rotation_ends_every_node_and_stops_the_table(tmp_path):
    rig = SimulatedRig(RigOptions(table_link=str(tmp_path / "table"), imu_link=str(tmp_path / "imu"), seed=4))
    rig.start()
    proc = None
    nodes = []
    try:
        proc = subprocess.Popen(
            [str(executable("autocal")), "calibrate", "--imu-port", rig.imu_path, "--table-port", rig.table_path,
             "--procedure", str(SHORT), "--out", str(tmp_path / "runs")],
            env=ros_environment(), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            stdin=subprocess.DEVNULL, start_new_session=True)
        wait_for(lambda: _rotating(rig.table) or proc.poll() is not None, 120, message="a ROTATE step on the table")
        assert proc.poll() is None, f"autocal calibrate ended with {proc.returncode} before the first rotation"
        # The command's one child is its fork server (autocal/forkserver.py); the nodes are the server's.
        found, servers = graph_processes(proc.pid)
        assert len(servers) == 1, f"expected the command's fork server, found {servers}"
        assert sorted(found.values()) == ["calib_sequencer", "calib_solver", "imu_bridge", "rotary_table"], found
        nodes = [*found, *servers]
        killed_at = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        wait_for(lambda: not any(alive(pid) for pid in nodes), 2.0,
                 message=f"every node and the fork server ({nodes}) to exit within 2 s of the SIGKILL")
        gone_after = time.monotonic() - killed_at
        aborts = [t for t, command in rig.table.commands if command == "AB" and t >= killed_at]
        after = [command for t, command in rig.table.commands if t >= killed_at]
        assert aborts, f"no AB on the controller's wire after the command was killed mid-rotation: {after}"
        assert not _rotating(rig.table), "the table still turns"
        print(f"nodes gone {gone_after:.2f} s after SIGKILL; AB {aborts[0] - killed_at:.2f} s after it")
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(10)
        for pid in nodes:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        rig.stop()


def test_a_node_started_by_hand_is_not_ended_by_the_death_of_another_process(tmp_path):
    """The parent-death signal is the launcher's: a node started from a shell that ends keeps running."""
    shell = subprocess.Popen(
        ["bash", "-c", f"{executable('calib_solver')} --ros-args -r __node:=hand_solver & echo $!"],
        env=ros_environment(), stdout=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL, start_new_session=True)
    node = int(shell.stdout.readline())
    try:
        shell.wait(10)
        assert alive(node)
        deadline = time.monotonic() + 2.0
        wait_for(lambda: time.monotonic() > deadline or not alive(node), 5, message="2 s to pass")
        assert alive(node), "a node started by hand ended with the shell that started it"
    finally:
        if alive(node):
            os.kill(node, signal.SIGTERM)
            wait_for(lambda: not alive(node), 10, message="the hand-started node to end")


TIE = ("import os, sys, time; from autocal_core.supervision import PARENT_ENV, die_with_parent; "
       "tied = die_with_parent(); print(tied, PARENT_ENV in os.environ, flush=True); "
       "sys.stdin.readline()")


def test_a_node_whose_launcher_is_already_gone_ends_at_once():
    # The launcher may die between starting a node and the node's prctl: the node then sees another parent.
    env = ros_environment()
    env["AUTOCAL_PARENT_PID"] = "1"   # not this test's process: as if the launcher had gone and init adopted it
    done = subprocess.run([sys.executable, "-c", TIE], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == -signal.SIGTERM, (done.returncode, done.stdout, done.stderr)
    assert done.stdout == ""


def test_the_tie_ends_the_node_when_its_launcher_is_killed_and_is_not_inherited():
    # The launcher: a Python process that starts the "node" with its own pid in the environment, as
    # autocal.graph does, and reports the node's pid; the node reports that the variable is gone from its
    # environment (a process it starts is not tied to a parent it does not have).
    launcher_code = ("import os, subprocess, sys; env = dict(os.environ, AUTOCAL_PARENT_PID=str(os.getpid())); "
                     f"node = subprocess.Popen([sys.executable, '-c', {TIE!r}], env=env, stdin=subprocess.PIPE, "
                     "stdout=subprocess.PIPE, text=True, start_new_session=True); "
                     "print(node.pid, node.stdout.readline().strip(), flush=True); sys.stdin.readline()")
    launcher = subprocess.Popen([sys.executable, "-c", launcher_code], env=ros_environment(), stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True, start_new_session=True)
    node = None
    try:
        pid, tied, inherited = launcher.stdout.readline().split()
        node = int(pid)
        assert (tied, inherited) == ("True", "False")
        assert alive(node)
        os.kill(launcher.pid, signal.SIGKILL)
        launcher.wait(10)
        wait_for(lambda: not alive(node), 2.0, message="the node to end within 2 s of its launcher's SIGKILL")
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait(10)
        if node is not None and alive(node):
            os.kill(node, signal.SIGKILL)
