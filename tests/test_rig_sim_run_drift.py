"""The simulated unit keeps its truth across runs for one seed; the error model's run_drift ages it per run."""

import pathlib

import numpy as np
import pytest
import yaml

from autocal_core.layout import load_layout
from rig_sim.error_model import ErrorModelError, build_error_model

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "src" / "autocal_core" / "layouts" / "scc4.yaml"
MODEL = ROOT / "src" / "rig_sim" / "config" / "error_model_scc4.yaml"


def _model(run_index=0, drift=None, seed=5):
    data = yaml.safe_load(MODEL.read_text())
    if drift is not None:
        data["run_drift"] = drift
    return build_error_model(data, load_layout(LAYOUT), seed=seed, run_index=run_index)


def test_one_seed_is_one_unit_whatever_the_run():
    first, again, later = _model(), _model(), _model(run_index=3)
    for name in first.layout.triads:
        np.testing.assert_array_equal(first.correction(name), again.correction(name))
        np.testing.assert_array_equal(first.correction(name), later.correction(name))   # no run_drift: no ageing
    # `autocal calibrate` asks the store for the unit's earlier runs before the simulator starts only then.
    assert not first.ages and not _model(drift={"gyro": {"bias": 0.0}}).ages
    assert _model(drift={"gyro": {"bias": 0.01}}).ages and _model(drift={"accel": {"scale": 1e-4}}).ages


def test_run_drift_adds_its_steps_per_earlier_run_and_nothing_else():
    drift = {"accel": {"bias": 0.001, "scale": 0.0005}, "gyro": {"bias": 0.01}}
    base, aged = _model(0, drift), _model(2, drift)
    for name, sensor in base.sensors.items():
        other = aged.sensors[name]
        step = drift[sensor.kind]
        np.testing.assert_allclose(other.bias - sensor.bias, 2 * step["bias"], rtol=1e-12)
        np.testing.assert_allclose(other.scale - sensor.scale, 2 * step.get("scale", 0.0), atol=1e-15)
        np.testing.assert_array_equal(other.misalignment, sensor.misalignment)
        np.testing.assert_array_equal(other.noise_rms, sensor.noise_rms)


@pytest.mark.parametrize("drift, entry", [
    ({"accel": {"bias": "a lot"}}, "run_drift.accel.bias"),
    ({"accel": {"offset": 1.0}}, "run_drift.accel"),
    ({"magnetometer": {}}, "run_drift"),
    ({"gyro": {"scale": 0.5}}, "run_drift.gyro.scale"),
])
def test_a_bad_run_drift_names_its_entry(drift, entry):
    with pytest.raises(ErrorModelError) as info:
        _model(1, drift)
    assert info.value.entry == entry
