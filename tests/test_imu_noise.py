"""Noise characterisation: the streaming Allan deviation equals allantools', the IEEE 952 fits recover the
simulator's truth within their uncertainty, and `autocal noise` reads a foreign rosbag2 MCAP bag."""

import subprocess

import allantools
import numpy as np
import pytest
import yaml

from imu_noise.allan import AllanAccumulator
from imu_noise.fit import fit_channel
from imu_noise.noise import analyse
from imu_noise.outputs import KALIBR_KEYS, write_outputs
from noise_bags import write_rosbags_imu_bag

G = 9.80665
TERMS = ("white_noise", "bias_instability", "random_walk")


def _noise(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, 2)) + np.cumsum(rng.standard_normal((n, 2)) * 0.01, axis=0) + [5.0, -3.0]


def test_the_streamed_deviation_is_allantools_oadev_whatever_the_blocks():
    rate, y = 50.0, _noise(30_000)
    acc = AllanAccumulator(rate, 2)
    rng = np.random.default_rng(1)
    i = 0
    while i < len(y):                                  # uneven blocks, down to a single sample
        step = int(rng.choice([1, 7, 300, 4096]))
        acc.add(y[i:i + step])
        i += step
    dev = acc.result()
    exact = dev.stride == 1
    assert exact.sum() >= 15 and (~exact).sum() >= 5
    for c in range(2):
        taus, ref, _, _ = allantools.oadev(y[:, c], rate=rate, data_type="freq", taus=dev.tau[exact])
        np.testing.assert_allclose(taus, dev.tau[exact])
        np.testing.assert_allclose(dev.adev[exact, c], ref, rtol=1e-9)
        # Strided taus: allantools' own estimator with that stride, exactly, and oadev within 3 %.
        phase = allantools.frequency2phase(y[:, c], rate)
        for m, d, value in zip(dev.m[~exact], dev.stride[~exact], dev.adev[~exact, c]):
            strided = allantools.allantools.calc_adev_phase(phase, rate, m, d)[0]
            assert value == pytest.approx(strided, rel=1e-9)
        _, full, _, _ = allantools.oadev(y[:, c], rate=rate, data_type="freq", taus=dev.tau[~exact][:4])
        np.testing.assert_allclose(dev.adev[~exact, c][:4], full, rtol=0.03)


def test_a_block_of_the_wrong_width_is_refused():
    acc = AllanAccumulator(10.0, 3)
    with pytest.raises(ValueError, match="2 channels"):
        acc.add(np.zeros((5, 2)))


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    from calib_sequencer.offline_recording import write_recording
    run = tmp_path_factory.mktemp("noise") / "run"
    write_recording(run, 600.0, seed=4)
    return run


def test_the_fits_recover_the_simulators_truth_within_their_uncertainty(sim_run):
    result = analyse(sim_run)
    truth = yaml.safe_load((sim_run / "sim_truth.yaml").read_text())["noise"]
    (sn,) = result.streams
    assert sn.stream.messages == 120_000 and sn.stream.lost_frames == 0
    assert sn.deviation.rate_hz == pytest.approx(200.0)
    assert len(sn.stream.axes) == 16
    for name in sn.stream.axes:
        fit = sn.fits[name]
        factor = G if name.startswith("acc") else np.pi / 180
        for key in TERMS:
            term, true = getattr(fit, key), truth[name][key] * factor
            assert abs(term.value - true) <= 3 * term.sigma, (name, key, term, true)
        # 10 minutes: the white noise within 10 %, and the terms each dominate somewhere.
        assert fit.white_noise.value == pytest.approx(truth[name]["white_noise"] * factor, rel=0.10)
        assert fit.white_noise.tau_range_s[0] < 0.1 and fit.white_noise.tau_range_s[1] > 0.15
        assert fit.random_walk.tau_range_s is not None and fit.random_walk.tau_range_s[1] > 30


def test_the_noise_files_of_a_run(sim_run, tmp_path):
    result = analyse(sim_run)
    written = write_outputs(result, tmp_path)
    names = {p.name for p in written}
    assert {"noise.yaml", "imu.yaml", "noise.html"} <= names
    kalibr = yaml.safe_load((tmp_path / "imu.yaml").read_text())
    assert list(kalibr) == list(KALIBR_KEYS)
    assert kalibr["rostopic"] == "/imu/imu1/data_raw" and kalibr["update_rate"] == pytest.approx(200.0)
    noise = yaml.safe_load((tmp_path / "noise.yaml").read_text())
    gyro = noise["streams"]["/imu/raw_frame"]["groups"]["gyro_lo"]["x"]
    assert gyro["field"] == "gyro1.rate"
    # Datasheet units: deg/sqrt(h) = rad/sqrt(s) * 180/pi * 60.
    assert gyro["white_noise"]["datasheet"]["unit"] == "deg/sqrt(h)"
    assert gyro["white_noise"]["datasheet"]["value"] == pytest.approx(
        gyro["white_noise"]["si"]["value"] * 180 / np.pi * 60)
    assert kalibr["gyroscope_noise_density"] >= gyro["white_noise"]["si"]["value"]
    assert "<img src='data:image/png;base64," in (tmp_path / "noise.html").read_text()


def test_autocal_noise_on_a_foreign_rosbags_bag(tmp_path):
    bag, _ = write_rosbags_imu_bag(tmp_path / "robot_bag", 100.0, 900.0, accel_n=2e-3, accel_k=2e-4,
                                   gyro_n=1e-4, gyro_k=1e-5, seed=3)
    out = tmp_path / "out"
    proc = subprocess.run(["autocal", "noise", str(bag), "--topic", "/robot/imu", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    kalibr = yaml.safe_load((out / "imu.yaml").read_text())
    assert kalibr["rostopic"] == "/robot/imu" and kalibr["update_rate"] == pytest.approx(100.0)
    noise = yaml.safe_load((out / "noise.yaml").read_text())
    groups = noise["streams"]["/robot/imu"]["groups"]
    for kind, n, k in (("accel", 2e-3, 2e-4), ("gyro", 1e-4, 1e-5)):
        for axis in "xyz":
            e = groups[kind][axis]
            assert abs(e["white_noise"]["si"]["value"] - n) <= 3 * e["white_noise"]["si"]["sigma"]
            assert e["white_noise"]["si"]["value"] == pytest.approx(n, rel=0.05)
            assert abs(e["random_walk"]["si"]["value"] - k) <= 3 * e["random_walk"]["si"]["sigma"]
            # No flicker in this bag: B is zero or indistinguishable from it.
            assert e["bias_instability"]["si"]["value"] <= 3 * e["bias_instability"]["si"]["sigma"]


def test_bad_inputs_get_one_line_and_exit_2(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all" * 10)
    proc = subprocess.run(["autocal", "noise", str(junk)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "junk.mcap" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    bag, _ = write_rosbags_imu_bag(tmp_path / "short", 50.0, 2.0, 1e-3, 0.0, 1e-3, 0.0)
    proc = subprocess.run(["autocal", "noise", str(bag), "--topic", "/nothing/here"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and "/nothing/here" in proc.stderr, proc.stderr
    proc = subprocess.run(["autocal", "noise", str(tmp_path / "missing")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no such run directory or bag" in proc.stderr


def test_the_bridges_covariances_from_a_noise_file(sim_run, tmp_path):
    from imu_noise.noise_file import NoiseFileError, field_noise_rms
    write_outputs(analyse(sim_run), tmp_path)
    rms = field_noise_rms(tmp_path / "noise.yaml")
    truth = yaml.safe_load((sim_run / "sim_truth.yaml").read_text())["noise"]
    assert set(rms) == set(truth)
    for name, value in rms.items():   # per sample at 200 Hz, in the field's unit
        assert value == pytest.approx(truth[name]["white_noise"] * np.sqrt(200.0), rel=0.10)
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: autocal-calibration/1\n")
    with pytest.raises(NoiseFileError, match="bad.yaml: format"):
        field_noise_rms(bad)


def test_autocal_record_then_noise_on_the_simulated_rig(tmp_path):
    proc = subprocess.run(["autocal", "record", "--sim", "--duration", "40s", "--out", str(tmp_path / "runs"),
                           "--seed", "3"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (run,) = list((tmp_path / "runs").iterdir())
    assert (run / "bag" / "bag_0.mcap").is_file()
    proc = subprocess.run(["autocal", "noise", str(run)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    noise = yaml.safe_load((run / "noise" / "noise.yaml").read_text())
    truth = yaml.safe_load((run / "sim_truth.yaml").read_text())["noise"]
    stream = noise["streams"]["/imu/raw_frame"]
    # The rate from the frames' stamps, lost frames included: a simulator starved of CPU keeps real time
    # only on average (it was 47.7 Hz over one recording at load 11, 49.9 Hz over its whole life).
    assert stream["duration_s"] == pytest.approx(40.0, abs=3.0) and stream["rate_hz"] == pytest.approx(50.0, rel=0.06)
    for group in stream["groups"].values():
        for entry in group.values():
            factor = G if entry["kind"] == "accel" else np.pi / 180
            true = truth[entry["field"]]["white_noise"] * factor
            # 40 s of the reference unit behind its 5 Hz filter: the white noise within 4 sigma.
            assert abs(entry["white_noise"]["si"]["value"] - true) <= 4 * entry["white_noise"]["si"]["sigma"], entry


def test_autocal_noise_puts_its_result_into_the_named_store(sim_run, tmp_path):
    from autocal_store.store import Store
    store = tmp_path / "lab.sqlite"
    proc = subprocess.run(["autocal", "noise", str(sim_run), "--out", str(tmp_path / "out"), "--store", str(store),
                           "--unit", "U9"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"stored: noise of unit U9 in {store}" in proc.stdout
    record = Store(str(store)).latest("U9", "noise")
    assert record is not None and record.kind == "noise"
    truth = yaml.safe_load((sim_run / "sim_truth.yaml").read_text())["noise"]
    stored = {t.name: t for t in record.triads}
    assert {"acc1", "gyro_lo"} <= set(stored)
    # In the triad's own units per sqrt(Hz), as the store's Kalibr export reads them: the truth's white noise.
    for triad, field in (("acc1", "acc1.x"), ("gyro_lo", "gyro1.rate")):
        p = stored[triad].parameters
        assert p["noise_density"][0] == pytest.approx(truth[field]["white_noise"], rel=0.10), (triad, p)
    # Without a unit the store is refused by name; without a store nothing is stored and nothing is asked.
    proc = subprocess.run(["autocal", "noise", str(sim_run), "--out", str(tmp_path / "out2"), "--store", str(store)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "name it with --unit" in proc.stderr, proc.stderr
