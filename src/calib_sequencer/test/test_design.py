"""Predicted beside achieved: a module turned on the board is predicted as the fit found it mounted."""

import numpy as np
import pytest

from autocal_core.layout import default_layout_file, load_layout
from calib_sequencer import design
from calib_sequencer import plan as plan_module
from calib_sequencer import procedure as procedure_module
from calib_solver import prediction
from calib_solver.estimator import SolveOptions, solve_triad
from calib_solver.observations import Observation
from rotary_table.limits import Limits

BRIDGE = {"accel_noise_g": 0.003, "gyro_noise_deg_s": 0.06, "sensor_noise": ["gyro3=0.14", "acc3=0.005"]}
PROCEDURES = procedure_module.pathlib.Path(__file__).parents[1] / "procedures"
# raw x reads true y, raw y reads true z, raw z reads true x (the simulated unit's acc3, rig_sim's error model)
TURNED = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]])


@pytest.fixture(scope="module")
def short():
    limits = Limits()
    procedure = procedure_module.load(PROCEDURES / "short.yaml", limits)
    return procedure, plan_module.validate(procedure, limits)


def _achieved(triad, windows, noise, mounting):
    """The fit of a module mounted `mounting` (small scale and bias errors), each window at its predicted sem: with
    4 poses for 4 columns the fit has no residual, so its sigmas are the sems' and the design's alone."""
    sensor = mounting @ np.diag([1.002, 0.997, 1.001])
    observations = [Observation(step=w.step, kind=w.kind, triad=triad, reference=np.asarray(w.reference),
                                raw=sensor @ np.asarray(w.reference) + np.array([0.01, -0.02, 0.005]),
                                samples=noise.window.frames(w.duration_s), duration_s=w.duration_s,
                                sem=noise.sem(triad, w.duration_s), pose=w.pose)
                    for w in windows]
    return solve_triad(triad, observations, SolveOptions())


def _sigmas(fit):
    """bias, scale and the six misalignment sigmas (the diagonal is no parameter)."""
    mis = np.asarray(fit["misalignment_sigma"])
    return np.concatenate([fit["bias_sigma"], fit["scale_sigma"], mis[~np.eye(3, dtype=bool)]])


def test_a_turned_module_is_predicted_as_mounted_and_the_unturned_prediction_would_be_far_off(short):
    procedure, plan = short
    layout = load_layout(default_layout_file())
    noise = prediction.from_bridge(layout, BRIDGE)
    options = design.solve_options(procedure, {})
    predicted = design.predict(plan, layout, noise, options)
    achieved = {"acc3": _achieved("acc3", design.windows(plan)["accel"], noise, TURNED),
                "acc1": _achieved("acc1", design.windows(plan)["accel"], noise, np.eye(3))}
    assert np.array_equal(achieved["acc3"].fit["nominal_axes"], TURNED)
    mounted = design.as_mounted(predicted, achieved, plan, layout, noise, options)
    for name in ("acc1", "acc3"):
        np.testing.assert_allclose(_sigmas(mounted[name].fit), _sigmas(achieved[name].fit), rtol=0.01)
    # acc1 sits as the unit's axes: its prediction is the plain one, not made again.
    assert mounted["acc1"] is predicted["acc1"]
    # short.yaml determines the unit's axes unequally: the unturned prediction of acc3 is up to ~1.7 times off.
    ratio = _sigmas(achieved["acc3"].fit) / _sigmas(predicted["acc3"].fit)
    assert ratio.max() > 1.4 and ratio.min() < 0.7
    table = design.table(mounted, achieved, layout)
    rows = [line.split() for line in table.splitlines()[1:] if line.startswith("acc3")]
    assert rows and all(abs(float(row[-1]) - 1.0) <= 0.01 for row in rows), table
