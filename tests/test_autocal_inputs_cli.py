"""Every file autocal's offline and startup checks read, broken: exit 2, one line naming the file, no traceback."""

import shutil

import pytest

from rostest_support import ROOT
from test_autocal_cli import PROCEDURES, autocal

LAYOUT = ROOT / "src" / "autocal_core" / "layouts" / "six_dof.yaml"
RIG = ROOT / "src" / "autocal" / "config" / "rig.yaml"
RUN = ROOT / "bags" / "sim_short_run"



def _cut(valid):
    """The file cut three characters into a line of its second half (a copy interrupted mid-line; a file
    cut exactly between two entries can still be a valid, shorter file)."""
    start = valid.index(b"\n", len(valid) // 2) + 1
    indent = len(valid[start:]) - len(valid[start:].lstrip(b" "))
    return valid[:start + indent + 3]


# What a broken file can be: another format, another encoding, cut short.
BROKEN = {
    "binary": lambda valid: b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)),
    "latin1": lambda valid: valid.replace(b"\n", "\n# temp\xe9rature\n".encode("latin-1"), 1),
    "truncated": _cut,
}


def assert_one_line_error(done, path):
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr and "Traceback" not in done.stdout, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert str(path) in lines[0], done.stderr


def _broken(tmp_path, valid_file, how, name=None):
    path = tmp_path / (name or valid_file.name)
    path.write_bytes(BROKEN[how](valid_file.read_bytes()))
    return path


@pytest.mark.parametrize("how", BROKEN)
def test_solve_of_a_broken_observation_file(how, tmp_path):
    path = _broken(tmp_path, RUN / "observations.csv", how)
    assert_one_line_error(autocal("solve", path, "--out", tmp_path / "out" / "cal.yaml"), path)
    assert not (tmp_path / "out").exists()


def test_solve_of_an_observation_file_with_huge_values(tmp_path):
    lines = (RUN / "observations.csv").read_text().splitlines(keepends=True)
    cells = lines[1].split(",")
    cells[6] = "1e308"  # raw_x
    path = tmp_path / "observations.csv"
    path.write_text("".join([lines[0], ",".join(cells), *lines[2:]]))
    done = autocal("solve", path)
    assert_one_line_error(done, path)
    assert "line 2, column raw_x: '1e308' is out of range" in done.stderr


def test_solve_of_a_directory(tmp_path):
    assert_one_line_error(autocal("solve", tmp_path), tmp_path)


@pytest.mark.parametrize("how", BROKEN)
def test_validate_with_a_broken_parameter_file(how, tmp_path):
    path = _broken(tmp_path, RIG, how)
    assert_one_line_error(autocal("validate", PROCEDURES / "short.yaml", "--params", path), path)


@pytest.mark.parametrize("entry, value, message", [
    ("    seed: 1", "    seed: .nan", "rig_sim.seed: nan must be a finite number"),
    ("    seed: 1", "    seed: [1, a]", "rig_sim.seed: [1, 'a'] is not a parameter value"),
    ("    layout_file: \"\"            # empty: autocal_core", "    layout_file: [a]  #",
     "rig_sim.layout_file: ['a'] must be a file or directory name"),
    ("    settle_time_s: 0.5", "    settle_time_s: fast", "calib_sequencer.settle_time_s: 'fast' (allowed: a duration >= 0 s)"),
    ("    table:\n", "    table: 7\n    old_table:\n", "calib_sequencer.table: must be a mapping"),
])
def test_validate_with_wrong_values_in_the_parameter_file(entry, value, message, tmp_path):
    text = RIG.read_text()
    assert entry in text
    path = tmp_path / "rig.yaml"
    path.write_text(text.replace(entry, value, 1))
    done = autocal("validate", PROCEDURES / "short.yaml", "--params", path)
    assert_one_line_error(done, path)
    assert message in done.stderr


@pytest.mark.parametrize("how", BROKEN)
def test_calibrate_with_a_broken_layout_starts_nothing(how, tmp_path):
    path = _broken(tmp_path, LAYOUT, how)
    done = autocal("calibrate", "--sim", "--layout", path, "--procedure", PROCEDURES / "short.yaml",
                   "--out", tmp_path / "runs")
    assert_one_line_error(done, path)
    assert "invalid layout" in done.stderr and not (tmp_path / "runs").exists()


@pytest.mark.parametrize("how", BROKEN)
def test_calibrate_with_a_broken_parameter_file_starts_nothing(how, tmp_path):
    path = _broken(tmp_path, RIG, how)
    done = autocal("calibrate", "--sim", "--params", path, "--procedure", PROCEDURES / "short.yaml",
                   "--out", tmp_path / "runs")
    assert_one_line_error(done, path)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("how", BROKEN)
def test_calibrate_with_a_broken_error_model_starts_nothing(how, tmp_path):
    model = _broken(tmp_path, ROOT / "src" / "rig_sim" / "config" / "error_model_six_dof.yaml", how)
    params = tmp_path / "rig.yaml"
    params.write_text(RIG.read_text().replace('    error_model_file: ""', f'    error_model_file: "{model}"', 1))
    done = autocal("calibrate", "--sim", "--params", params, "--layout", LAYOUT,
                   "--procedure", PROCEDURES / "short.yaml", "--out", tmp_path / "runs")
    assert_one_line_error(done, model)
    assert "invalid error model" in done.stderr and not (tmp_path / "runs").exists()


@pytest.mark.parametrize("how", BROKEN)
def test_recalibrate_a_run_whose_calibration_file_is_broken(how, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(RUN, run)
    path = _broken(tmp_path, RUN / "calibration.yaml", how)
    shutil.move(path, run / "calibration.yaml")
    done = autocal("recalibrate", run, "--out", tmp_path / "out")
    assert_one_line_error(done, run / "calibration.yaml")
    assert not (tmp_path / "out").exists()
