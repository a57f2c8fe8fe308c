"""The predicted uncertainty: the window noise of the firmware chain, the noise figures' inputs, and the prediction
against the scatter of real fits."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from autocal_core.layout import default_layout_file, load_layout
from calib_solver import prediction, synthetic
from calib_solver.estimator import SolveOptions, solve_triad
from calib_solver.observations import average_window


@pytest.fixture(scope="module")
def layout():
    return load_layout(default_layout_file())


def chain_frames(rng, seconds, sigma=1.0, fs=500.0, fc=5.0, decimation=10):
    """White noise per internal sample through the firmware's filter and decimation (rig_sim's chain)."""
    b, a = prediction.butterworth2(fc, fs)
    n = int(seconds * fs)
    warm = 2000
    x = rng.normal(scale=sigma, size=n + warm)
    y = lfilter(b, a, x)[warm:]
    return y.reshape(-1, decimation).mean(axis=1)


def test_window_variance_matches_the_chain_by_simulation():
    rng = np.random.default_rng(3)
    w = prediction.WindowNoise(50.0)
    means = np.array([chain_frames(rng, 2.0).mean() for _ in range(3000)])
    predicted = w.mean_factor(2.0)
    # 3000 draws: the sample std is within 4 % of the truth at > 3 sigma.
    assert abs(means.std(ddof=1) / predicted - 1) < 0.04
    frames = chain_frames(rng, 200.0)
    assert abs(frames.std() / w.frame_factor() - 1) < 0.03


def test_long_windows_are_worth_their_internal_samples_and_frames_are_correlated():
    w = prediction.WindowNoise(50.0)
    assert w.mean_factor(60.0) == pytest.approx(1 / math.sqrt(60 * 500), rel=1e-3)
    tau = w.frames(5.0) / w.effective_frames(5.0)
    assert 4.0 < tau < 5.5          # docs/sensor-unit.md: sigma/sqrt(N) under-states by about 2.2 times
    short = prediction.WindowNoise(50.0, filter_cutoff_hz=20.0)
    assert short.frames(5.0) / short.effective_frames(5.0) < tau


def test_the_estimators_own_sem_agrees_with_the_prediction():
    rng = np.random.default_rng(5)
    w = prediction.WindowNoise(50.0)
    sems = [average_window(np.column_stack([chain_frames(rng, 5.0, 0.003) for _ in range(3)])).sem
            for _ in range(200)]
    assert np.median(sems) / (0.003 * w.mean_factor(5.0)) == pytest.approx(1.0, abs=0.1)


def test_bridge_parameters_give_per_field_noise(layout):
    noise = prediction.from_bridge(layout, {"accel_noise_g": 0.002, "gyro_noise_deg_s": 0.05,
                                            "sensor_noise": ["gyro3=0.14", "acc3=0.005", ""]})
    assert noise.rms["gyro_hi"] == (0.05, 0.14, 0.05)
    assert noise.rms["gyro_lo"] == (0.05, 0.05, 0.05)
    assert noise.rms["acc3"] == (0.005,) * 3 and noise.rms["acc1"] == (0.002,) * 3


@pytest.mark.parametrize("params, words", [
    ({"accel_noise_g": -1.0}, ["accel_noise_g", ">= 0"]),
    ({"sensor_noise": ["gyro3"]}, ["sensor_noise", "'sensor=rms'"]),
    ({"gyro_noise_deg_s": "x"}, ["gyro_noise_deg_s"]),
])
def test_bad_bridge_parameters_are_named(layout, params, words):
    with pytest.raises(prediction.NoiseError) as info:
        prediction.from_bridge(layout, params)
    assert all(w in str(info.value) for w in words)


def test_noise_file_subset(layout, tmp_path):
    path = tmp_path / "noise.yaml"
    path.write_text("accel: {density: 0.0002}\ngyro: {density: 0.004}\n"
                    "triads: {gyro_hi: {density: [0.004, 0.01, 0.004]}}\nfirmware: {filter_cutoff_hz: 10}\n")
    noise = prediction.load_noise(path, layout)
    scale = math.sqrt(500 / 2)
    assert noise.rms["acc1"] == pytest.approx((0.0002 * scale,) * 3)
    assert noise.rms["gyro_hi"][1] == pytest.approx(0.01 * scale)
    assert noise.window.filter_cutoff_hz == 10
    # A long window's mean has the variance density^2 / (2 T) whatever the chain.
    assert noise.sem("acc1", 100.0)[0] == pytest.approx(0.0002 / math.sqrt(200.0), rel=1e-3)


@pytest.mark.parametrize("text, words", [
    ("accel: {density: 1}\n", ["no density for triad gyro_lo"]),
    ("accel: 1\ngyro: 1\nwhat: 2\n", ["unknown entry what"]),
    ("accel: 1\ngyro: {density: [1, 2]}\n", ["gyro.density", "[x, y, z]"]),
    ("accel: 1\ngyro: 1\ntriads: {nope: 1}\n", ["triads.'nope'", "not a triad"]),
    ("accel: 1\ngyro: 1\nfirmware: {filter_cutoff_hz: 300}\n", ["filter_cutoff_hz", "half the internal rate"]),
    ("[1, 2]\n", ["expected a mapping"]),
])
def test_bad_noise_files_are_named(layout, tmp_path, text, words):
    path = tmp_path / "noise.yaml"
    path.write_text(text)
    with pytest.raises(prediction.NoiseError) as info:
        prediction.load_noise(path, layout)
    message = str(info.value)
    assert str(path) in message and all(w in message for w in words), message


def test_prediction_is_the_scatter_of_real_fits():
    """Six poses, white noise of the predicted sem on each average: the fits scatter as predicted."""
    rng = np.random.default_rng(11)
    windows = [prediction.Window(k + 1, "accel", synthetic.kinematics.specific_force(*pose), 5.0, pose)
               for k, pose in enumerate(synthetic.SIX_POSES)]
    noise = prediction.NoiseFigures({"acc": (0.003, 0.004, 0.005)}, prediction.WindowNoise(50.0), "test")
    predicted = prediction.predict_triad("acc", windows, noise).fit
    sensor = synthetic.Sensor.random(rng)
    sem = noise.sem("acc", 5.0)
    biases = []
    for _ in range(200):
        obs = synthetic.accel_observations(sensor, rng, 0.0, triad="acc")
        for o in obs:
            o.raw = o.raw + sem * rng.normal(size=3)
            o.sem = sem
        biases.append(solve_triad("acc", obs, SolveOptions()).fit["bias"])
    spread = np.std(biases, axis=0, ddof=1)
    np.testing.assert_allclose(spread / predicted["bias_sigma"], 1.0, atol=0.2)   # 200 fits: the std within 5 %, 4 sigma
    assert predicted["bias_sigma"][2] > predicted["bias_sigma"][0]
