"""The calib_sequencer node rejects invalid procedures before anything moves, naming every issue, and keeps running."""

import pathlib

from action_msgs.msg import GoalStatus

from test_calib_sequencer_support import RunClient

BAD = """
name: bad
time_limit: 5
steps:
  - {command: HOME}
  - {command: MOVE, pos_ia: 200, pos_oa: 0}
  - {command: ROTATE, speed_ia: 45, time: 1}
  - {command: ROTATE, pos_ia: 0, pos_oa: 150, speed_oa: 40, time: 10}
  - {command: STATIC, pos_ia: 0, pos_oa: 0}
  - {command: SPIN}
"""

NO_TABLE_OVERRUN = """
name: over
time_limit: 2
steps:
  - {command: WAIT, time: 1.5}
  - {command: WAIT, time: 1.5}
"""


def test_invalid_procedures_are_refused_with_every_issue_and_nothing_recorded(node_processes, ros_context, tmp_path):
    runs = tmp_path / "runs"
    sequencer = node_processes("calib_sequencer", ["--ros-args", "-p", f"output_root:={runs}"])
    client = RunClient(ros_context)
    try:
        client.wait_for_server()
        status, result = client.run(30, procedure_yaml=BAD, unit_name="u1")
        assert status == GoalStatus.STATUS_ABORTED and not result.success
        message = result.message
        for expected in ("step 2: pos_ia = 200.0", "step 3: speed_ia = 45.0", "step 5: time = None",
                         "step 6: command = 'SPIN'"):
            assert expected in message, message
        assert "limit" in message and "procedure_yaml: 4 error(s)" in message
        # Schema-valid but the plan breaks limits: the cable wrap and the time limit, both reported.
        fixed = BAD.replace("pos_ia: 200", "pos_ia: 20").replace("speed_ia: 45", "speed_ia: 4")
        fixed = "\n".join(line for line in fixed.splitlines() if "SPIN" not in line and "STATIC" not in line)
        status, result = client.run(30, procedure_yaml=fixed, unit_name="u1")
        assert status == GoalStatus.STATUS_ABORTED
        assert "step 4: speed_oa = 40.0" in result.message and "360" in result.message
        assert "procedure: time_limit = 5" in result.message
        status, result = client.run(30, procedure_yaml=NO_TABLE_OVERRUN, unit_name="u1")
        assert "time_limit = 2" in result.message
        status, result = client.run(30, procedure_file="/nonexistent/p.yaml", unit_name="u1")
        assert status == GoalStatus.STATUS_ABORTED and "/nonexistent/p.yaml" in result.message
        assert not runs.exists(), "a refused procedure must not create a run"
        assert sequencer.alive()
    finally:
        client.close()


def test_shipped_procedures_are_found_by_name(node_processes, ros_context, tmp_path):
    # Valid procedure, but no sensor stream and no table: the run aborts before moving, with the reason.
    runs = tmp_path / "runs"
    node_processes("calib_sequencer", ["--ros-args", "-p", f"output_root:={runs}", "-p", "server_timeout_s:=1.0"])
    client = RunClient(ros_context)
    try:
        client.wait_for_server()
        status, result = client.run(30, procedure_file="short", unit_name="unit 7")
        assert status == GoalStatus.STATUS_ABORTED
        assert "table action table/home is not available" in result.message
        run = pathlib.Path(result.run_directory)
        assert run.parent == runs and run.name.endswith("-unit_7")
        assert (run / "bag" / "metadata.yaml").exists() and (run / "procedure.yaml").read_text().startswith("#")
    finally:
        client.close()
