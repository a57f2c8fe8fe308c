"""Before a run, `autocal calibrate` tells a node still starting from an instrument that does not answer: with the
sensor unit streaming and a table port nobody answers, it ends in one line naming the port and what the table
node reported."""

import os

from rostest_support import ROOT, Command, wait_for
from test_rig_sim_node import start_node

PROCEDURE = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"


def test_a_silent_table_port_is_named_with_the_table_nodes_own_error(node_processes, tmp_path):
    sim = start_node(node_processes, tmp_path)     # its sensor unit streams; its table port is left unused
    wait_for(lambda: (tmp_path / "imu").exists() or not sim.alive(), 60, message="rig_sim's links")
    assert sim.alive(), sim.output()
    master, slave = os.openpty()                   # a controller that never answers
    try:
        table = os.ttyname(slave)
        cmd = Command("calibrate", "--imu-port", tmp_path / "imu", "--table-port", table,
                      "--procedure", PROCEDURE, "--out", tmp_path / "runs", cwd=tmp_path)
        try:
            code = cmd.wait(240)
        finally:
            cmd.kill()
    finally:
        os.close(master)
        os.close(slave)
    assert code == 2, cmd.text
    assert f"table not responding on {table} (waited 15 s); the rotary_table node reports it not connected: " \
        in cmd.text, cmd.text
    assert "Traceback" not in cmd.text
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
