"""The planner's core: targets, the allocation against the estimator's own prediction, the pose path, and a planned
procedure that validates and beats six_position for the same targets."""

import math

import numpy as np
import pytest

from autocal_core.layout import default_layout_file, load_layout
from calib_sequencer import design, planner
from calib_sequencer import plan as plan_module
from calib_sequencer import procedure as procedure_module
from calib_solver import prediction
from calib_solver.estimator import SolveOptions
from rotary_table.limits import Limits

BRIDGE = {"accel_noise_g": 0.003, "gyro_noise_deg_s": 0.06, "sensor_noise": ["gyro3=0.14", "acc3=0.005"]}
SIX = procedure_module.load(procedure_module.pathlib.Path(__file__).parents[1] / "procedures" / "six_position.yaml")


@pytest.fixture(scope="module")
def layout():
    return load_layout(default_layout_file())


@pytest.fixture(scope="module")
def noise(layout):
    return prediction.from_bridge(layout, BRIDGE)


def test_candidates_reach_every_face_and_corner_within_the_limits():
    cands = planner.accel_candidates(Limits())
    refs = np.array([c.reference for c in cands])
    assert np.allclose(np.linalg.norm(refs, axis=1), 1.0, atol=1e-3)
    for axis in range(3):
        for sign in (1, -1):
            assert any(np.allclose(r, sign * np.eye(3)[axis], atol=1e-6) for r in refs)
    assert sum(np.all(np.abs(np.abs(r) - 3 ** -0.5) < 1e-3) for r in refs) == 8
    for c in cands:
        for ia, oa in c.poses:
            assert np.allclose(plan_module.static_reference(ia, oa), c.reference, atol=1e-4)
    gyro = planner.gyro_candidates(Limits(max_speed=30.0))
    assert max(abs(c.rate) for c in gyro) == 30.0 and {c.axis for c in gyro} == {"inner", "outer"}


def test_targets_from_a_file_and_their_errors(layout):
    targets = planner.targets_from_mapping({"accel": {"bias": 1e-4}, "triads": {"acc3": {"bias": 2e-4}}}, layout)
    assert set(targets) == {"acc1", "acc2", "acc3", "acc4"}
    assert targets["acc3"]["bias z"] == 2e-4 and targets["acc1"]["bias x"] == 1e-4
    for data, words in (({"accel": {"bias": -1}}, "accel.bias"), ({"gyro": {"offset": 1}}, "gyro"),
                        ({"triads": {"x": {"bias": 1}}}, "not a triad"), ({"what": 1}, "unknown entry what"),
                        ({}, "no targets")):
        with pytest.raises(planner.PlanError, match=words):
            planner.targets_from_mapping(data, layout, "t.yaml")


def test_the_shortest_pose_path_visits_every_pose_once():
    cands = [c for c in planner.accel_candidates(Limits()) if np.count_nonzero(np.abs(c.reference) > 1e-6) == 1]
    steps, end = planner._accel_steps([(c, 1.0) for c in cands], (0.0, 0.0), Limits())
    refs = [tuple(np.round(plan_module.static_reference(s["pos_ia"], s["pos_oa"]), 6)) for s in steps]
    assert len(set(refs)) == 6 and (steps[-1]["pos_ia"], steps[-1]["pos_oa"]) == end
    moves = sum(plan_module._move_time(Limits(), a, b) for a, b in
                zip([(0.0, 0.0)] + [(s["pos_ia"], s["pos_oa"]) for s in steps[:-1]],
                    [(s["pos_ia"], s["pos_oa"]) for s in steps]))
    six = [(0, 0), (90, 90), (0, 90), (-90, 90), (0, -90), (0, -180)]          # six_position's order
    theirs = sum(plan_module._move_time(Limits(), a, b) for a, b in zip([(0, 0)] + six[:-1], six))
    assert moves <= theirs + 1e-9


def test_a_plan_like_six_position_reaches_its_prediction_in_less_time(layout, noise):
    limits = Limits()
    six_plan = plan_module.validate(SIX, limits)
    options = design.solve_options(SIX, {"earth_rate": "pairing"})
    wanted = planner.targets_like(design.predict(six_plan, layout, noise, options), layout)
    result = planner.plan_procedure(wanted, layout, noise, limits, options=options, latitude=49.2, heading=0.0)
    # It validates as written, and the estimator's own prediction of it meets every target.
    again = plan_module.validate(procedure_module.parse(result.text, "planned", limits), limits)
    predicted = design.predict(again, layout, noise, options)
    for triad, targets in wanted.items():
        units = "g" if layout.triads[triad].kind == "accel" else "deg/s"
        got = {label: s for label, s, _ in prediction.parameter_sigmas(predicted[triad].fit, units)}
        assert all(got[label] <= sigma * (1 + 1e-9) for label, sigma in targets.items()), triad
    # The gyros average the windows at rest too (their bias for free): the goal, 0.6 of six_position.
    assert again.procedure.gyro_at_rest
    assert again.physical_minimum <= 0.6 * six_plan.physical_minimum
    assert all(p.window >= planner.MIN_WINDOW_S for p in again.steps if p.kind)
    assert again.max_wrap <= limits.cable_wrap


def test_loose_accel_targets_need_no_rotations_and_the_shortest_windows(layout, noise):
    wanted = planner.targets_from_mapping({"accel": {"bias": 1e-3, "scale": 1e-3, "misalignment": 1.0}}, layout)
    result = planner.plan_procedure(wanted, layout, noise, Limits(), options=SolveOptions())
    plan = result.plan
    assert all(p.kind != "gyro" for p in plan.steps)       # no gyro targets: no rotations
    assert math.isclose(min(p.window for p in plan.steps if p.kind), planner.MIN_WINDOW_S)
