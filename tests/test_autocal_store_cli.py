"""The store's commands and `autocal verify` as a user runs them: real run directories, a real SQLite store,
the certificate printed by Chromium; and calibrate + verify end to end on the simulated rig."""

import json
import pathlib
import shutil
import subprocess

import pytest
import yaml

from rostest_support import ROOT, executable, ros_environment

RUN = ROOT / "bags" / "sim_short_run"
SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"
VERIFICATION = ROOT / "src" / "calib_sequencer" / "procedures" / "verification.yaml"


def autocal(*args, cwd, timeout=120, env=None):
    done = subprocess.run([str(executable("autocal")), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**ros_environment(), "AUTOCAL_STORE": "", **(env or {})},
                          stdin=subprocess.DEVNULL)
    return done.returncode, done.stdout, done.stderr


@pytest.fixture
def lab(tmp_path):
    """A copy of a real recorded run and a store file beside it."""
    run = tmp_path / "runs" / RUN.name
    shutil.copytree(RUN, run)
    return tmp_path, run, tmp_path / "lab.sqlite"


def _identity(path, source):
    """The identity calibration of the same triads (a unit never calibrated)."""
    data = yaml.safe_load(source.read_text())
    for triad in data["triads"].values():
        triad["matrix"] = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(3)]
    data["run"] = "identity"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_import_units_history_and_every_export(lab):
    cwd, run, store = lab
    code, out, err = autocal("store", "import", run, "--store", store, cwd=cwd)
    assert code == 0, err
    assert f"stored: calibration {RUN.name and '20261214T052625Z-sim'} of unit sim (flagged)" in out
    code, out, _ = autocal("store", "import", run, "--store", store, cwd=cwd)
    assert code == 0 and out.startswith("already in the store")

    code, out, _ = autocal("units", "--store", store, cwd=cwd)
    assert code == 0 and "sim" in out and "20261214T052625Z-sim" in out

    code, out, _ = autocal("history", "sim", "--store", store, cwd=cwd)
    assert code == 0 and out.strip() == "2026-12-14 05:26:52  20261214T052625Z-sim  flagged  first calibration"

    code, out, _ = autocal("export", "sim", "--format", "kalibr", "--store", store, cwd=cwd)
    assert code == 0 and set(yaml.safe_load(out)) == {"imu1", "imu2", "imu3", "imu4"}
    code, out, err = autocal("export", "sim", "--format", "imucal-json", "--out", cwd / "imu.json",
                             "--store", store, cwd=cwd)
    assert code == 0, err
    assert json.loads((cwd / "imu.json").read_text())["cal_type"] == "Ferraris"
    code, out, err = autocal("export", "sim", "--format", "calconsts", "--out", cwd / "fw", "--store", store, cwd=cwd)
    assert code == 0, err
    assert sorted(p.name for p in (cwd / "fw").iterdir()) == ["calConsts.c", "calConsts.h"]
    code, out, _ = autocal("export", "sim", "--at", "2026-12-14", "--format", "autocal", "--store", store, cwd=cwd)
    assert code == 0 and "format: autocal-calibration/1" in out


def test_the_store_comes_from_the_environment_and_defaults_beside_the_output_root(lab):
    cwd, run, store = lab
    code, _, err = autocal("store", "import", run, cwd=cwd, env={"AUTOCAL_STORE": str(store)})
    assert code == 0, err and store.exists()
    code, _, err = autocal("store", "import", run, cwd=cwd)
    assert code == 0, err
    assert (cwd / "autocal-store.sqlite").exists()   # default: beside ./runs


@pytest.mark.parametrize("args, message", [
    (("history", "nobody"), "no unit 'nobody'"),
    (("export", "sim", "--at", "last tuesday", "--format", "kalibr"), "not an ISO 8601 date"),
    (("export", "sim", "--at", "2020-01-01", "--format", "kalibr"), "has no calibration by 2020-01-01"),
    (("store", "import", "no-such-run"), "no such run directory"),
    (("units", "--store", "mysql://db/x"), "unknown kind of URL"),
])
def test_bad_input_is_one_line_and_exit_2(lab, args, message):
    cwd, run, store = lab
    assert autocal("store", "import", run, "--store", store, cwd=cwd)[0] == 0
    if "--store" not in args:
        args = (*args, "--store", store)
    code, out, err = autocal(*args, cwd=cwd)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_verify_offline_passes_with_the_calibration_and_fails_with_the_identity(lab):
    cwd, run, store = lab
    assert autocal("store", "import", run, "--store", store, cwd=cwd)[0] == 0
    code, out, err = autocal("verify", "--offline", run, "--unit", "sim", "--procedure", VERIFICATION,
                             "--store", store, cwd=cwd, timeout=240)
    assert code == 0, out + err
    assert out.splitlines()[-2 if "certificate" not in out.splitlines()[-1] else -3] != ""
    assert "\nPASS\n" in out and (run / "verification_result.yaml").exists()
    result = yaml.safe_load((run / "verification_result.yaml").read_text())
    assert result["status"] == "PASS" and result["calibration"]["run"] == "20261214T052625Z-sim"
    certificate = (run / "certificate.html").read_text()
    assert "Calibration certificate" in certificate and "U (k = 2)" in certificate and "PASS" in certificate
    assert (run / "certificate.pdf").read_bytes().startswith(b"%PDF")

    identity = _identity(cwd / "identity.yaml", run / "calibration.yaml")
    code, out, err = autocal("verify", "--offline", run, "--unit", "sim", "--procedure", VERIFICATION,
                             "--calibration", identity, "--store", store, cwd=cwd, timeout=240)
    assert code == 1 and "\nFAIL\n" in out, out + err


def test_a_drifting_simulated_unit_calibrated_twice_then_verified(tmp_path):
    """Calibrate twice (the error model's run_drift ages the unit by its calibrations in the store: history
    flags it), then verify on the rig: PASS with the calibration in force, FAIL with the identity."""
    from ament_index_python.packages import get_package_share_directory
    share = pathlib.Path(get_package_share_directory("rig_sim"), "config")
    model = yaml.safe_load((share / "error_model_scc4.yaml").read_text())
    model["run_drift"] = {"accel": {"bias": 0.002}, "gyro": {"bias": 0.05}}
    (tmp_path / "drifting.yaml").write_text(yaml.safe_dump(model, sort_keys=False))
    params = yaml.safe_load((ROOT / "src" / "autocal" / "config" / "rig.yaml").read_text())
    params["rig_sim"]["ros__parameters"]["error_model_file"] = str(tmp_path / "drifting.yaml")
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    store, runs = tmp_path / "lab.sqlite", tmp_path / "runs"
    common = ("--params", tmp_path / "rig.yaml", "--out", runs, "--store", store)
    for _ in range(2):
        code, out, err = autocal("calibrate", "--sim", "--unit", "D1", "--procedure", SHORT, *common,
                                 cwd=tmp_path, timeout=400)
        assert code == 0, out + err
        assert "store: calibration" in out and "of unit D1" in out
    last = sorted(runs.iterdir())[-1]
    assert (last / "certificate.html").exists() and (last / "certificate.pdf").exists()
    assert yaml.safe_load((last / "run.yaml").read_text())["unit"] == "D1"

    code, out, err = autocal("history", "D1", "--store", store, cwd=tmp_path)
    lines = out.strip().splitlines()
    assert code == 0 and len(lines) == 2, out + err
    assert "first calibration" in lines[0] and "DRIFT" not in lines[0]
    assert "DRIFT" in lines[1] and "acc1.bias" in lines[1] and "gyro_lo.bias" in lines[1]

    # The rig's unit as it was at its last calibration: the calibration in force passes.
    code, out, err = autocal("verify", "--sim", "--unit", "D1", *common, cwd=tmp_path, timeout=600)
    assert code == 0 and "\nPASS\n" in out, out + err
    identity = _identity(tmp_path / "identity.yaml", last / "calibration.yaml")
    code, out, err = autocal("verify", "--sim", "--unit", "D1", "--calibration", identity, *common,
                             cwd=tmp_path, timeout=600)
    assert code == 1 and "\nFAIL\n" in out, out + err
    code, out, _ = autocal("units", "--store", store, cwd=tmp_path)
    assert code == 0 and "D1" in out and out.splitlines()[-1].endswith("FAIL")
