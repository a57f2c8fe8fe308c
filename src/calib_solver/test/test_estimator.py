"""The estimator: exact recovery, uncertainties at the Cramer-Rao bound, refusals, flags, model options."""

import dataclasses

import numpy as np
import pytest

from calib_solver import synthetic as syn
from calib_solver.estimator import SolveError, SolveOptions, solve, solve_triad
from calib_solver.observations import Observation

EXACT = 1e-9


@pytest.mark.parametrize("method", ["sensor_model", "correction"])
def test_noise_free_six_positions_recover_the_matrix_exactly(method):
    rng = np.random.default_rng(1)
    sensor = syn.Sensor.random(rng, scale_error=0.05, misalignment=0.02, bias=0.1)
    cal = solve(syn.accel_observations(sensor), SolveOptions(method=method))
    triad = cal.triads["acc1"]
    assert np.abs(triad.matrix - sensor.correction()).max() < EXACT
    assert np.abs(triad.fit["bias"] - sensor.bias).max() < EXACT
    assert np.abs(triad.fit["scale"] - np.linalg.norm(sensor.s, axis=1)).max() < EXACT
    assert triad.fit["max_abs_residual"].max() < EXACT and triad.fit["rms_residual"].max() < EXACT


def test_noise_free_counts_scale_sensor_is_recovered_exactly():
    # Raw in counts (the imucal recordings): the fit does not assume a scale near one.
    rng = np.random.default_rng(2)
    sensor = syn.Sensor.random(rng, gain=2048.0, bias=50.0)
    triad = solve(syn.accel_observations(sensor)).triads["acc1"]
    assert np.abs(triad.matrix - sensor.correction()).max() < EXACT * 1e-3
    assert np.abs(triad.apply(sensor.read(np.array([0.3, -0.4, 0.866]))) - [0.3, -0.4, 0.866]).max() < EXACT


@pytest.mark.parametrize("method", ["sensor_model", "correction"])
def test_noise_free_multi_rate_gyro_with_earth_rate_known_is_exact(method):
    rng = np.random.default_rng(3)
    sensor = syn.Sensor.random(rng)
    obs = syn.gyro_observations(sensor, rates=(5, 10, 15, 20, 40), latitude=49.2, heading=30.0)
    known = SolveOptions(method=method, earth_rate="known", latitude=49.2, heading=30.0)
    assert np.abs(solve(obs, known).triads["gyro_lo"].matrix - sensor.correction()).max() < EXACT


def test_earth_rate_known_uses_the_mounting_rotation():
    from autocal_core import kinematics
    rng = np.random.default_rng(13)
    sensor = syn.Sensor.random(rng)
    mount = kinematics.rot_z(30.0) @ kinematics.rot_x(10.0)
    half = [t for t in syn.GYRO_TURNS if t[:2] in ((0, 0), (90, 0))] + [(0, 0, 0, 1), (0, 0, 0, -1)]
    obs = syn.gyro_observations(sensor, rates=(10, 20), latitude=49.2, heading=20.0, mount=mount, turns=half)
    known = {"earth_rate": "known", "latitude": 49.2, "heading": 20.0}
    with_mount = SolveOptions.from_mapping({**known, "mount": mount.tolist()})
    assert np.abs(solve(obs, with_mount).triads["gyro_lo"].matrix - sensor.correction()).max() < EXACT
    without = solve(obs, SolveOptions.from_mapping(known)).triads["gyro_lo"]
    assert np.abs(without.matrix - sensor.correction()).max() > 1e-5
    with pytest.raises(SolveError, match="options.mount: not a rotation"):
        SolveOptions.from_mapping({"mount": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]})
    with pytest.raises(SolveError, match="options.mount: expected 3 rows of 3 numbers"):
        SolveOptions.from_mapping({"mount": [[1, 0], [0, 1]]})


def test_earth_rate_is_cancelled_by_pairing_and_not_without_it():
    rng = np.random.default_rng(4)
    sensor = syn.Sensor.random(rng)
    paired = syn.gyro_observations(sensor, rates=(10,), latitude=49.2, heading=10.0)
    triad = solve(paired).triads["gyro_lo"]
    assert np.abs(triad.matrix - sensor.correction()).max() < EXACT
    assert not [f for f in triad.flags if f.startswith("earth_rate")]
    # Only the axis-up half: reversing the direction alone leaves Earth rate in the bias.
    half = syn.gyro_observations(sensor, rates=(10,), latitude=49.2, heading=10.0,
                                 turns=[t for t in syn.GYRO_TURNS if t[:2] in ((0, 0), (90, 0))]
                                 + [(0, 0, 0, 1), (0, 0, 0, -1)])
    triad = solve(half).triads["gyro_lo"]
    assert any(f.startswith("earth_rate_not_cancelled") for f in triad.flags)
    assert np.abs(triad.matrix - sensor.correction()).max() > 1e-5
    known = solve(half, SolveOptions(earth_rate="known", latitude=49.2, heading=10.0)).triads["gyro_lo"]
    assert np.abs(known.matrix - sensor.correction()).max() < EXACT
    one_way = syn.gyro_observations(sensor, turns=[(0, 0, 1, 0), (0, 0, 0, 1), (90, 0, 0, 1)],
                                    static_poses=[(0, 0)])
    flags = solve(one_way).triads["gyro_lo"].flags
    assert "earth_rate_unpaired:step(s) 1,2,3 have no opposite direction" in flags


def test_g_sensitivity_is_recovered_with_static_gyro_observations():
    rng = np.random.default_rng(5)
    sensor = syn.Sensor.random(rng, g_sensitivity=0.05)
    obs = syn.gyro_observations(sensor, rates=(10, 20), static_poses=syn.SIX_POSES)
    triad = solve(obs, SolveOptions(g_sensitivity=True)).triads["gyro_lo"]
    c = np.linalg.inv(sensor.s)
    assert np.abs(triad.matrix - sensor.correction()).max() < EXACT
    assert np.abs(triad.g_sensitivity - (-c @ sensor.g_sensitivity)).max() < EXACT
    # Without static observations the force over whole turns lies along the rotation axis only.
    with pytest.raises(SolveError, match="triad gyro_lo: cannot fit the force_x term"):
        solve(syn.gyro_observations(sensor, rates=(10,)), SolveOptions(g_sensitivity=True))


def test_temperature_term_of_bias_is_recovered():
    rng = np.random.default_rng(6)
    sensor = syn.Sensor.random(rng, temp_coefficient=2e-3)
    temps = np.linspace(15.0, 35.0, 12)
    obs = syn.accel_observations(sensor, poses=syn.SIX_POSES * 2, temperatures=temps)
    triad = solve(obs, SolveOptions(temperature=True)).triads["acc1"]
    t0 = triad.temperature["reference"]
    c = np.linalg.inv(sensor.s)
    assert t0 == pytest.approx(temps.mean())
    assert np.abs(triad.matrix[:, :3] - c).max() < EXACT
    assert np.abs(np.array(triad.temperature["coefficient"]) - (-c @ sensor.temp_coefficient)).max() < EXACT
    truth = np.array([0.0, 0.6, 0.8])
    raw = sensor.read(truth, temperature=31.0)
    assert np.abs(triad.apply(raw, temperature=31.0) - truth).max() < EXACT
    with pytest.raises(SolveError, match="temperature does not vary"):
        solve(syn.accel_observations(sensor, temperatures=[20.0] * 6), SolveOptions(temperature=True))
    with pytest.raises(SolveError, match=r"missing at step\(s\) \[1, 2, 3, 4, 5, 6\]"):
        solve(syn.accel_observations(sensor), SolveOptions(temperature=True))


def test_uncertainties_of_six_positions_are_the_cramer_rao_bounds():
    # docs/estimation.md: sigma_b = sigma / sqrt(6); scale and misalignment sigma / (sqrt(2) g).
    rng = np.random.default_rng(7)
    sigma = 2e-4
    obs = syn.accel_observations(syn.Sensor.random(rng, scale_error=0, misalignment=0, bias=0), rng, sigma)
    fit = solve(obs).triads["acc1"].fit
    assert np.allclose(fit["bias_sigma"], sigma / np.sqrt(6), rtol=1e-3)
    assert np.allclose(fit["scale_sigma"], sigma / np.sqrt(2), rtol=1e-2)
    off = ~np.eye(3, dtype=bool)
    assert np.allclose(fit["misalignment_sigma"][off], sigma / np.sqrt(2), rtol=1e-2)
    assert fit["weighted"] and fit["dof"] == 6


def test_outlier_is_flagged_by_its_step():
    rng = np.random.default_rng(8)
    sigma = 1e-4
    sensor = syn.Sensor.random(rng)
    obs = syn.accel_observations(sensor, rng, sigma, poses=syn.SIX_POSES * 3)
    obs[7].raw = obs[7].raw + [0, 0, 40 * sigma]
    triad = solve(obs).triads["acc1"]
    assert "outlier:step 8" in triad.flags
    assert [r["step"] for r in triad.fit["residuals"] if r["outlier"]] == [8]


def test_unweighted_fit_without_sem_reports_uncertainty_from_scatter():
    rng = np.random.default_rng(9)
    sensor = syn.Sensor.random(rng)
    obs = syn.accel_observations(sensor, rng, 1e-3, poses=syn.SIX_POSES * 4, with_sem=False)
    fit = solve(obs).triads["acc1"].fit
    assert not fit["weighted"] and "unweighted:no observation has a sem" in fit["flags"]
    assert np.all((fit["bias_sigma"] > 1e-4) & (fit["bias_sigma"] < 5e-4))


def _obs(refs, raw=None, triad="acc1", kind="accel"):
    raw = refs if raw is None else raw
    return [Observation(i + 1, kind, triad, r, w, 10, 1.0) for i, (r, w) in enumerate(zip(refs, raw))]


def test_refusals_name_the_triad_and_what_is_missing():
    eye = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    with pytest.raises(SolveError, match=r"triad acc1: 3 observation\(s\); at least 4 independent"):
        solve(_obs(eye[:3]))
    with pytest.raises(SolveError, match="triad acc1: the references span only one axis direction"):
        solve(_obs([[0, 0, 1], [0, 0, -1], [0, 0, 1], [0, 0, -1]]))
    with pytest.raises(SolveError, match="triad acc1: the references span only a plane"):
        solve(_obs(eye[:4]))
    with pytest.raises(SolveError, match="triad acc1: the references do not separate bias from scale"):
        solve(_obs([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0]]))
    bad = _obs(eye)
    bad[2].raw = np.array([0.0, np.nan, 0.0])
    with pytest.raises(SolveError, match="triad acc1: step 3 holds a non-finite raw value"):
        solve(bad)
    mixed = _obs(eye) + _obs(eye, kind="gyro")
    with pytest.raises(SolveError, match="triad acc1: mixes kinds"):
        solve(mixed)
    with pytest.raises(SolveError, match="sensitivity matrix is singular"):
        solve(_obs(eye, [[1, 1, 0], [-1, -1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, -1]]))
    with pytest.raises(SolveError, match="no observations"):
        solve([])
    gyro = syn.gyro_observations(syn.Sensor.random(np.random.default_rng(0)))
    for o in gyro:
        o.pose = None
    with pytest.raises(SolveError, match=r"triad gyro_lo: earth_rate: known needs pose_ia/pose_oa"):
        solve(gyro, SolveOptions(earth_rate="known", latitude=49.2))
    with pytest.raises(SolveError, match="neither force_x/y/z nor pose_ia/oa"):
        solve(gyro, SolveOptions(g_sensitivity=True))


def test_refused_triad_refuses_the_whole_solve_and_names_it():
    eye = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    with pytest.raises(SolveError, match="triad acc2"):
        solve(_obs(eye) + _obs(eye[:2], triad="acc2"))


@pytest.mark.parametrize("mapping, message", [
    ({"method": "magic"}, "options.method: 'magic' (allowed: sensor_model, correction)"),
    ({"earth_rate": "yes"}, "options.earth_rate: 'yes' (allowed: pairing, known, ignore)"),
    ({"earth_rate": "known"}, "options.latitude: required with earth_rate: known"),
    ({"latitude": 123}, "options.latitude: 123 (allowed: -90..90 deg)"),
    ({"weighted": "no"}, "options.weighted: 'no' (allowed: true, false)"),
    ({"outlier_sigma": 0}, "options.outlier_sigma: 0 (allowed: > 0)"),
    ({"colour": 1}, "unknown option(s) colour"),
])
def test_bad_options_are_refused(mapping, message):
    with pytest.raises(SolveError) as err:
        SolveOptions.from_mapping(mapping)
    assert message in str(err.value)


def test_gyro_angle_observations_equal_the_rate_form():
    rng = np.random.default_rng(10)
    sensor = syn.Sensor.random(rng)
    rate_obs = syn.gyro_observations(sensor, rates=(30,), turns=syn.GYRO_TURNS[:4] + syn.GYRO_TURNS[4:12:2])
    angle_obs = [dataclasses.replace(o, kind="gyro_angle", reference=o.reference * o.duration_s,
                                     raw=o.raw * o.duration_s) for o in rate_obs]
    a = solve_triad("g", rate_obs)
    b = solve_triad("g", angle_obs)
    assert np.abs(a.matrix - b.matrix).max() < EXACT and np.abs(b.matrix - sensor.correction()).max() < EXACT


def test_alike_windows_pool_their_sems_and_others_keep_theirs():
    from calib_solver.estimator import pooled_sem

    def obs(samples, speed=None):
        return Observation(1, "gyro", "g", np.zeros(3), np.zeros(3), samples, samples / 50, speed=speed)
    rows = [obs(50), obs(50), obs(250), obs(50, (20, 0)), obs(50, (0, -20)), obs(50, (40, 0)),
            obs(50), obs(50)]
    sem = np.array([[1.0, 2, 3], [3, 2, 1], [5, 5, 5], [2, 2, 2], [4, 4, 4], [7, 7, 7], [2, 2, 2], [2, 2, 20]])
    out = pooled_sem(rows, sem)
    # 50 frames at rest: the last window's z is far noisier than the group's (motion in it): its own sem.
    np.testing.assert_allclose(out[[0, 1, 6, 7]], [[4.5 ** 0.5, 2, (14 / 3) ** 0.5]] * 3 + [[4.5 ** 0.5, 2, 20]])
    np.testing.assert_allclose(out[[2, 3, 4, 5]], [[5, 5, 5], [10 ** 0.5] * 3, [10 ** 0.5] * 3, [7, 7, 7]])


def test_sigmas_of_a_minimal_set_with_estimated_sems_keep_normal_tails():
    """Four poses of 50 frames each through the firmware's chain (2nd-order Butterworth at 5 Hz, 500 Hz, mean of
    10; docs/sensor-unit.md): each window's own sem rests on about 10 effective frames, and a zero-dof fit weighted
    by them has t-like errors (beyond 3 sigma 0.76 % of the time here, normal: 0.27 %); with the four windows'
    sems pooled 0.47 %, and the root mean square of error/sigma within a few percent of 1."""
    from scipy.signal import butter, lfilter
    from calib_solver.observations import average_window
    rng = np.random.default_rng(5)
    sensor = syn.Sensor.random(rng, scale_error=0.01, misalignment=0.005, bias=0.02)
    poses = ((0, -90), (0, 0), (0, 90), (90, 90))
    template = syn.accel_observations(sensor, poses=poses, samples=50)
    runs, z = 1500, []
    b, a = butter(2, 5.0 / 250.0)
    stream = lfilter(b, a, rng.standard_normal((runs * len(poses) * 100 * 10, 3)), axis=0)
    frames = stream.reshape(-1, 10, 3).mean(axis=1).reshape(runs, len(poses), 100, 3)[:, :, 50:]  # settled
    for r in range(runs):
        obs = []
        for o, window_frames in zip(template, 3e-3 * frames[r]):
            window = average_window(o.raw + window_frames)
            obs.append(dataclasses.replace(o, raw=window.mean, sem=window.sem))
        fit = solve_triad("acc1", obs).fit
        z += list((fit["bias"] - sensor.bias) / fit["bias_sigma"])
        z += list((fit["scale"] - np.linalg.norm(sensor.s, axis=1)) / fit["scale_sigma"])
    z = np.abs(np.array(z))
    assert 0.95 < np.sqrt(np.mean(z ** 2)) < 1.04
    assert np.mean(z > 3) < 0.0062
