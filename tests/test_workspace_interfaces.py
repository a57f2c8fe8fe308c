"""Every custom message, service and action of calib_interfaces crosses between two real nodes intact."""

import sys

import pytest
from autocal_core.actions import SafeActionClient

from calib_interfaces import action, msg, srv
from rostest_support import ROOT, call_until_answered, wait_for, wait_until_served

ECHO_NODE = ROOT / "tests" / "support" / "echo_node.py"


@pytest.fixture
def echo(node_processes):
    return node_processes("echo", name="interfaces_echo", command=[sys.executable, str(ECHO_NODE)])


@pytest.fixture
def client_node(spinning_node):
    return spinning_node


def sample_messages():
    raw = msg.RawFrame(sample_counter=16_777_215, field_names=["gyro1.rate", "acc1.x"],
                       values=[-12.5, 0.999755859375], lost_frames=3)
    raw.header.frame_id = "SCC4"
    raw.header.stamp.sec, raw.header.stamp.nanosec = 1_700_000_000, 123_456_789
    raw.receive_stamp.sec, raw.receive_stamp.nanosec = 1_700_000_000, 125_000_000
    state = msg.TableState(connected=True, inner_position=90.25, outer_position=-179.5,
                           inner_velocity=10.0, outer_velocity=-0.5, inner_moving=True,
                           motors_on=True, outer_wrap=-359.75, active_goal="rotate",
                           last_error_code=107, last_error_text="AXIS-1 NEGATIVE SOFTWARE LIMIT DETECTED")
    event = msg.StepEvent(event=msg.StepEvent.END, index=5, count=12, command="STATIC",
                          step_yaml="{command: STATIC, pos_ia: 0, pos_oa: 90, time: 5}",
                          observation_yaml="first_counter: 100\nlast_counter: 349\n", message="ok")
    summary = msg.ResidualSummary(triad="acc1", kind="accel", units="g", observations=6,
                                  max_abs_residual=[1e-4, 2e-4, 3e-4], rms_residual=[1e-5, 2e-5, 3e-5],
                                  flags=["outlier:step 7"])
    return [raw, state, event, summary]


def test_messages_round_trip(echo, client_node):
    for sent in sample_messages():
        name = type(sent).__name__
        received = []
        client_node.create_subscription(type(sent), f"echo/out/{name}", received.append, 10)
        publisher = client_node.create_publisher(type(sent), f"echo/in/{name}", 10)
        wait_for(lambda: publisher.get_subscription_count() > 0, 30, message=f"echo subscriber of {name}",
                 processes=[echo])

        def arrived():
            if not received:
                publisher.publish(sent)  # repeated until the echo's publisher is matched too
            return received
        wait_for(arrived, 30, interval=0.2, message=f"{name} echoed back", processes=[echo])
        assert received[0] == sent, name


def test_solve_service_round_trip(echo, client_node):
    client = client_node.create_client(srv.Solve, "echo/solve")
    assert client.wait_for_service(timeout_sec=30)
    request = srv.Solve.Request(observation_file="/runs/a/observations.csv", output_file="/runs/a/cal.yaml",
                                options_yaml="earth_rate: known", unit_name="unit-7", run_id="r1",
                                procedure_name="six_position", procedure_hash="ab12")
    response = call_until_answered(client, request, 30)   # the echo only answers: asking again is harmless
    assert response.success
    assert (response.message, response.calibration_file, response.constants_header) == (
        "earth_rate: known", "/runs/a/cal.yaml", "/runs/a/observations.csv")
    summary = response.residuals[0]
    assert (summary.triad, summary.kind, summary.units, summary.observations) == ("unit-7", "r1", "six_position", 7)
    assert list(summary.max_abs_residual) == [1.0, 2.0, 3.0] and summary.flags == ["ab12"]


@pytest.mark.parametrize("goal, check", [
    (action.Home.Goal(), lambda fb, res: res.success),
    (action.MoveTo.Goal(inner_angle=90.0, outer_angle=-45.5, speed=12.0),
     lambda fb, res: (fb.inner_position, fb.outer_position, res.inner_position) == (90.0, -45.5, 90.0)),
    (action.Rotate.Goal(inner_rate=-10.0, outer_rate=5.0, duration=2.5),
     lambda fb, res: (fb.inner_velocity, fb.outer_velocity, fb.steady, res.message) == (-10.0, 5.0, True, "2.5")),
    (action.RunProcedure.Goal(procedure_file="six_position.yaml", procedure_yaml="name: x",
                              output_root="/tmp/runs", unit_name="u1"),
     lambda fb, res: (fb.command, list(fb.live_names), list(fb.live_average), res.run_directory, res.message)
     == ("six_position.yaml", ["u1"], [1.5], "/tmp/runs", "name: x")),
], ids=["Home", "MoveTo", "Rotate", "RunProcedure"])
def test_actions_round_trip(echo, client_node, goal, check):
    action_type = {action.Home.Goal: action.Home, action.MoveTo.Goal: action.MoveTo,
                   action.Rotate.Goal: action.Rotate, action.RunProcedure.Goal: action.RunProcedure}[type(goal)]
    client = SafeActionClient(client_node, action_type, f"echo/{action_type.__name__}")
    wait_until_served(client_node, client, f"echo/{action_type.__name__}")
    feedback = []
    send = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback))
    handle = wait_for(lambda: send.result(), 30, message="goal accepted")
    assert handle.accepted
    result_future = handle.get_result_async()
    result = wait_for(lambda: result_future.result(), 30, message="result").result
    wait_for(lambda: feedback, 10, message="feedback")
    assert check(feedback[0], result)
