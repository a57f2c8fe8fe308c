"""The store on real SQLite files and a real PostgreSQL server: records, history and drift, dates, exports,
concurrent writers, a writer killed mid-transaction, migrations, bad input."""

import json
import math
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import sqlalchemy as sa
import yaml
from hypothesis import given, settings, strategies as st

from autocal_core import calibration as calibration_file
from autocal_store import export, history, runs, schema
from autocal_store.store import Record, Store, StoreError, TriadRecord, utc_time

ROOT = pathlib.Path(__file__).resolve().parents[3]
RUN = ROOT / "bags" / "sim_short_run"
PACKAGE_PATHS = [str(ROOT / "src" / p) for p in ("autocal_store", "autocal_core", "calib_solver")]


def make_record(run, when, bias=(0.0, 0.0, 0.0), bias_sigma=(1e-4,) * 3, scale=(1.0, 1.0, 1.0),
                scale_sigma=(1e-4,) * 3, unit="U1", status="ok", kind="calibration"):
    triad = TriadRecord("acc1", "accel", "g", np.hstack([np.eye(3), np.zeros((3, 1))]).tolist(),
                        {"bias": list(bias), "bias_sigma": list(bias_sigma), "scale": list(scale),
                         "scale_sigma": list(scale_sigma)}, {"rms_residual": [1e-4] * 3}, "ok")
    return Record(unit=unit, kind=kind, run=run, time=when, status=status, rig="test rig",
                  procedure_name="p", procedure_sha256="0" * 64, software="test", temperature=25.0,
                  run_directory="/nowhere", document={"run": run, "bias": list(bias), "scale": list(scale)},
                  triads=[triad])


@pytest.fixture
def run_copy(tmp_path):
    """A real recorded run directory (the simulated short run), copied so tests may write into it."""
    target = tmp_path / "20261214T052625Z-sim"
    shutil.copytree(RUN, target)
    return target


def test_a_run_directory_is_stored_once_with_its_identity(store_url, run_copy):
    with Store(store_url) as store:
        record, added = runs.import_run(store, run_copy)
        assert added
        again, added_again = runs.import_run(store, run_copy)
        assert not added_again and again.id == record.id
        stored = store.calibration_at("sim")
    cal = calibration_file.load(run_copy / "calibration.yaml")
    assert stored.run == cal.run == "20261214T052625Z-sim"
    assert stored.procedure_name == "short" and stored.procedure_sha256 == cal.procedure["sha256"]
    assert stored.time == utc_time(cal.created)
    assert stored.temperature == pytest.approx(26.47, abs=0.01)
    assert stored.run_directory == str(run_copy.resolve())
    assert {t.name for t in stored.triads} == set(cal.triads)
    acc1 = next(t for t in stored.triads if t.name == "acc1")
    assert acc1.matrix == cal.triads["acc1"].matrix.tolist()
    assert acc1.parameters["bias_sigma"] == cal.triads["acc1"].fit["bias_sigma"]
    # The short procedure does not cancel Earth rate: the gyros are flagged, so the calibration is.
    assert stored.status == "flagged"
    assert export.calibration_of(stored).triads["gyro_lo"].flags == cal.triads["gyro_lo"].flags


def test_the_same_run_with_other_content_is_refused(store_url):
    with Store(store_url) as store:
        store.add(make_record("r1", "2026-01-01T00:00:00Z"))
        with pytest.raises(StoreError, match="already has a calibration of run r1 with other content"):
            store.add(make_record("r1", "2026-01-01T00:00:00Z", bias=(0.1, 0, 0)))
        assert store.count("U1") == 1


def test_history_gives_changes_in_units_and_sigmas_and_flags_drift(store_url):
    sigma = 1e-4   # g, each calibration: combined sqrt(2) * 1e-4
    with Store(store_url) as store:
        store.add(make_record("r1", "2026-01-01T00:00:00Z"))
        store.add(make_record("r2", "2026-02-01T00:00:00Z", bias=(2 * sigma, 0, 0)))        # 1.4 sigma: no drift
        store.add(make_record("r3", "2026-03-01T00:00:00Z", bias=(2 * sigma + 5 * sigma, 0, 0),
                              scale=(1.0, 1.0 + 1e-3, 1.0)))                                  # 3.5 sigma; scale 7 sigma
        store.add(make_record("r4", "2026-03-15T00:00:00Z", status="failed"))
        entries = history.history(store.records("U1"))
    lines = [history.line(e) for e in entries]
    assert lines[0].startswith("2026-01-01 00:00:00  r1  ok  first calibration")
    assert "DRIFT" not in lines[1] and "bias [+0.2 +0 +0] mg (1.4 0.0 0.0 sigma)" in lines[1]
    assert lines[2].endswith("DRIFT acc1.bias, acc1.scale")
    assert "bias [+0.5 +0 +0] mg (3.5 0.0 0.0 sigma)" in lines[2]
    assert "scale [+0 +1000 +0] ppm (0.0 7.1 0.0 sigma)" in lines[2]
    assert lines[3] == "2026-03-15 00:00:00  r4  failed  (no calibration)"


def test_the_calibration_in_force_at_a_date(store_url):
    with Store(store_url) as store:
        store.add(make_record("jan", "2026-01-10T08:00:00+01:00"))
        store.add(make_record("jun", "2026-06-01T00:00:00Z"))
        store.add(make_record("jul-failed", "2026-07-01T00:00:00Z", status="failed"))
        assert store.calibration_at("U1", "2026-03-01").run == "jan"
        assert store.calibration_at("U1", "2026-06-01T00:00:00Z").run == "jun"
        assert store.calibration_at("U1").run == "jun"          # the failed one is never in force
        with pytest.raises(StoreError, match="unit 'U1' has no calibration by 2026-01-10T06:59:59Z"):
            store.calibration_at("U1", "2026-01-10T06:59:59Z")
        with pytest.raises(StoreError, match=r"no unit 'U9' \(units: U1\)"):
            store.calibration_at("U9")


def test_units_lists_the_last_calibration_and_verification(store_url):
    with Store(store_url) as store:
        store.add(make_record("c1", "2026-01-01T00:00:00Z", unit="A"))
        store.add(make_record("c2", "2026-02-01T00:00:00Z", unit="A"))
        store.add(make_record("v1", "2026-02-02T00:00:00Z", unit="A", kind="verification", status="PASS"))
        store.add(make_record("c1", "2026-01-05T00:00:00Z", unit="B"))
        rows = {name: (cal and cal.run, ver and ver.status) for name, cal, ver in store.units()}
    assert rows == {"A": ("c2", "PASS"), "B": ("c1", None)}


def test_noise_results_are_stored_through_add_noise(store_url):
    with Store(store_url) as store:
        store.add_noise("U1", "noise-1", "2026-05-01T00:00:00Z",
                        {"acc1": {"kind": "accel", "units": "g", "noise_density": [1e-4, 1e-4, 2e-4],
                                  "random_walk": [1e-6] * 3}}, rig="bench")
        noise = store.latest("U1", "noise")
    assert noise.triads[0].parameters["noise_density"] == [1e-4, 1e-4, 2e-4]


# --- concurrency and crashes ---------------------------------------------------------------------

WRITER = textwrap.dedent("""
    import sys, time
    sys.path[:0] = {paths!r}
    from autocal_store.store import Store
    sys.path.insert(0, {test_dir!r})
    from test_store import make_record
    store = Store(sys.argv[1])
    name, other = sys.argv[2], sys.argv[4]
    first = time.monotonic()
    for i in range(int(sys.argv[3])):
        store.add(make_record(f"{{name}}-{{i}}", f"2026-01-01T00:00:{{i % 60:02d}}Z", unit=f"unit{{i % 3}}"))
        if i == 0:
            # Go on only once the other writer has written too: the rest of both runs overlaps.
            deadline = time.monotonic() + 120
            while not any(r.run == f"{{other}}-0" for r in store.records("unit0")):
                if time.monotonic() > deadline:
                    sys.exit(f"writer {{other}} never wrote")
                time.sleep(0.01)
    print(time.time() - (time.monotonic() - first), time.time(), flush=True)
""")


def test_two_writer_processes_at_once_lose_nothing(store_url, tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(WRITER.format(paths=PACKAGE_PATHS, test_dir=str(pathlib.Path(__file__).parent)))
    Store(store_url).close()    # the schema first: the race under test is the writes, not the migration
    count = 60
    procs = [subprocess.Popen([sys.executable, str(script), store_url, name, str(count), other],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, other in (("a", "b"), ("b", "a"))]
    spans = []
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        spans.append(tuple(map(float, out.split())))
    # They really wrote at the same time (else the test proves nothing).
    assert max(s for s, _ in spans) < min(e for _, e in spans)
    with Store(store_url) as store:
        runs_by_unit = {u: [r.run for r in store.records(u)] for u in ("unit0", "unit1", "unit2")}
    stored = sorted(r for rs in runs_by_unit.values() for r in rs)
    assert stored == sorted(f"{n}-{i}" for n in ("a", "b") for i in range(count))


KILLED = textwrap.dedent("""
    import sys, time
    sys.path[:0] = {paths!r}
    from autocal_store.store import Store
    sys.path.insert(0, {test_dir!r})
    from test_store import make_record
    store = Store(sys.argv[1])
    with store.engine.begin() as conn:
        store._insert(conn, make_record("torn", "2026-01-02T00:00:00Z"))
        print("inside", flush=True)
        time.sleep(600)   # killed here, with the record and its triads written but not committed
""")


def test_a_writer_killed_mid_transaction_leaves_the_store_as_before(store_url, tmp_path):
    with Store(store_url) as store:
        store.add(make_record("before", "2026-01-01T00:00:00Z"))
    script = tmp_path / "killed.py"
    script.write_text(KILLED.format(paths=PACKAGE_PATHS, test_dir=str(pathlib.Path(__file__).parent)))
    proc = subprocess.Popen([sys.executable, str(script), store_url], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()      # blocks until the child is inside its transaction (or dies)
        assert line.strip() == "inside", proc.stderr.read()
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    with Store(store_url) as store:
        assert [r.run for r in store.records("U1")] == ["before"]
        with store.engine.connect() as conn:
            assert conn.execute(sa.select(sa.func.count()).select_from(schema.triads)).scalar_one() == 1
        # The dead writer's lock is gone: the next write goes through.
        store.add(make_record("after", "2026-01-03T00:00:00Z"))
        assert [r.run for r in store.records("U1")] == ["before", "after"]


# --- schema ----------------------------------------------------------------------------------------

def test_a_new_store_is_at_the_current_schema_version_and_a_newer_one_is_refused(store_url):
    with Store(store_url) as store:
        assert store.version() == schema.VERSION
        with store.engine.begin() as conn:
            conn.execute(schema.schema_version.update().values(version=schema.VERSION + 1))
    with pytest.raises(StoreError, match=f"schema version {schema.VERSION + 1} is newer than this autocal's"):
        Store(store_url)


def test_sqlite_runs_in_wal_mode_with_a_busy_timeout(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        with store.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() >= 10_000


# --- exports -----------------------------------------------------------------------------------------

def _stored(tmp_path, run_copy):
    store = Store(tmp_path / "s.sqlite")
    runs.import_run(store, run_copy)
    return store, store.calibration_at("sim")


def test_the_imucal_export_loads_in_imucal_and_calibrates_as_autocal_does(tmp_path, run_copy):
    from imucal.management import load_calibration_info
    store, record = _stored(tmp_path, run_copy)
    files = export.export(record, "imucal-json", imu="imu1")
    path = tmp_path / next(iter(files))
    path.write_text(next(iter(files.values())))
    info = load_calibration_info(path)
    assert type(info).__name__ == "FerrarisCalibrationInfo"
    cal = calibration_file.load(run_copy / "calibration.yaml")
    rng = np.random.default_rng(1)
    acc, gyr = rng.normal(0, 1, (20, 3)), rng.normal(0, 30, (20, 3))
    acc_out, gyr_out = info.calibrate(acc, gyr, acc_unit="g", gyr_unit="deg/s")
    accel, gyro = record.document["imus"].get("imu1", {}).get("accel", "acc1"), None
    pairs = export.imus(record, cal)
    accel, gyro = pairs["imu1"]
    np.testing.assert_allclose(acc_out, cal.apply(accel, acc) * 9.80665, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(gyr_out, cal.apply(gyro, gyr), rtol=1e-9, atol=1e-9)
    store.close()


def test_the_kalibr_export_is_the_sensor_model_in_si_units(tmp_path, run_copy):
    store, record = _stored(tmp_path, run_copy)
    text = next(iter(export.export(record, "kalibr").values()))
    data = yaml.safe_load(text)
    cal = calibration_file.load(run_copy / "calibration.yaml")
    imu = data["imu1"]
    assert imu["rostopic"] == "/imu/imu1/data_raw" and imu["model"] == "scale-misalignment"
    m = cal.triads[imu["accelerometers"]["triad"]].matrix
    raw = np.array([0.1, -0.2, 0.97])
    true = m[:, :3] @ raw + m[:, 3]
    # raw_SI = M true_SI + b
    np.testing.assert_allclose(np.array(imu["accelerometers"]["M"]) @ (true * 9.80665)
                               + np.array(imu["accelerometers"]["b"]), raw * 9.80665, rtol=1e-9)
    assert imu["accelerometer_noise_density"] > 0 and imu["gyroscope_noise_density"] > 0
    store.close()


def test_the_calconsts_and_autocal_exports_are_the_solvers_files(tmp_path, run_copy):
    from calib_solver import calconsts
    store, record = _stored(tmp_path, run_copy)
    cal = calibration_file.load(run_copy / "calibration.yaml")
    files = export.export(record, "calconsts")
    assert files == {"calConsts.h": calconsts.header_text(cal), "calConsts.c": calconsts.source_text(cal)}
    again = calibration_file.loads(export.export(record, "autocal")["calibration.yaml"])
    assert again.to_dict() == cal.to_dict()
    store.close()


# --- bad input ---------------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40))
def test_a_bad_time_is_a_one_line_store_error(text):
    try:
        value = utc_time(text)
    except StoreError as exc:
        assert "\n" not in str(exc).strip() and "ISO 8601" in str(exc)
    else:
        assert value.endswith("Z") and len(value) == 27


@settings(max_examples=60, deadline=None)
@given(st.text(max_size=30))
def test_a_bad_unit_or_run_name_is_refused_by_name(tmp_path_factory, name):
    path = tmp_path_factory.mktemp("bad") / "s.sqlite"
    with Store(path) as store:
        try:
            store.add(make_record("r", "2026-01-01T00:00:00Z", unit=name))
        except StoreError as exc:
            assert "unit" in str(exc) and "\n" not in str(exc)
            assert not name.strip() or not name.isprintable()
        else:
            assert store.latest(name).run == "r"


@pytest.mark.parametrize("where, message", [
    ("mysql://x/y", "unknown kind of URL"),
    ("postgresql://nobody@/none?host=/nonexistent-socket-dir", "cannot open"),
])
def test_a_store_that_cannot_be_opened_says_so_in_one_line(where, message):
    with pytest.raises(StoreError, match=message) as info:
        Store(where)
    assert "\n" not in str(info.value)


def test_a_directory_is_no_store(tmp_path):
    with pytest.raises(StoreError, match="is a directory"):
        Store(tmp_path)


def test_a_directory_that_is_no_run_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with Store(tmp_path / "s.sqlite") as store:
        with pytest.raises(StoreError, match="no unit named|not a run directory"):
            runs.import_run(store, tmp_path / "empty")


def test_a_recording_verified_offline_keeps_its_calibration_and_adds_the_verification(tmp_path, run_copy):
    from autocal_store import verification
    from calib_solver import observations
    cal = calibration_file.load(run_copy / "calibration.yaml")
    outcome = verification.evaluate(
        observations.read(run_copy / "observations.csv"), cal, {"accel_mg": 1.0, "gyro_deg_s": 0.01},
        unit="sim", run="v-" + run_copy.name, procedure={"name": "short", "sha256": "0" * 64},
        calibration_run=cal.run, calibration_source="file")
    assert outcome["status"] == "PASS"     # a calibration against its own windows: residuals ~ 0
    runs.write_verification_file(run_copy, outcome)
    with Store(tmp_path / "s.sqlite") as store:
        stored = runs.store_all(store, run_copy)
        assert [(r.kind, added) for r, added in stored] == [("calibration", True), ("verification", True)]
        ver = store.latest("sim", "verification")
        assert ver.verifies == cal.run and ver.status == "PASS"
        assert store.calibration_at("sim").run == cal.run


def test_the_identity_fails_verification_on_every_triad(run_copy):
    from autocal_store import verification
    from calib_solver import observations
    cal = calibration_file.load(run_copy / "calibration.yaml")
    identity = calibration_file.Calibration.identity({n: t.kind for n, t in cal.triads.items()})
    outcome = verification.evaluate(
        observations.read(run_copy / "observations.csv"), identity, {"accel_mg": 2.0, "gyro_deg_s": 0.05},
        unit="sim", run="v", procedure={"name": "short"}, calibration_run="", calibration_source="identity")
    assert outcome["status"] == "FAIL"
    assert {t["status"] for t in outcome["triads"].values()} == {"FAIL"}
    assert verification.summary(outcome).splitlines()[-1] == "FAIL"
