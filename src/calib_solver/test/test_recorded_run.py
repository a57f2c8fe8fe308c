"""Offline recalibration of a real recorded run (bags/sim_short_run: the whole graph on the simulated rig)."""

import pathlib
import shutil

import numpy as np
import pytest

from calib_solver import observations, outputs, recalibrate
from autocal_core import calibration

RUN = pathlib.Path(__file__).resolve().parents[3] / "bags" / "sim_short_run"


@pytest.fixture
def run(tmp_path):
    """A copy of the recorded run directory (recalibration reads the run's calibration beside the bag)."""
    copy = tmp_path / RUN.name
    shutil.copytree(RUN, copy)
    return copy


def test_recalibration_reproduces_the_online_calibration_of_the_run_exactly(run, tmp_path):
    online = calibration.load(run / "calibration.yaml")
    result = recalibrate.recalibrate(run, tmp_path / "again")
    assert list(result.calibration.triads) == list(online.triads)
    for name, triad in online.triads.items():
        # The run was solved before alike windows' sems were pooled (estimator.pooled_sem): new weights move
        # this zero-dof fit's matrix by rounding only.
        np.testing.assert_allclose(result.calibration.triads[name].matrix, triad.matrix, rtol=0, atol=1e-12,
                                   err_msg=name)
    assert {k: result.calibration.options[k] for k in online.options} == online.options
    # The observations re-extracted from the frames are those the run averaged online.
    recorded = observations.read(run / "observations.csv")
    assert len(result.observations) == len(recorded)
    for mine, theirs in zip(result.observations, recorded):
        assert (mine.step, mine.triad, mine.samples) == (theirs.step, theirs.triad, theirs.samples)
        assert np.array_equal(mine.raw, theirs.raw) and np.array_equal(mine.sem, theirs.sem)
        assert mine.temperature == theirs.temperature
    # and solving the run's observation file again gives the same numbers.
    again = outputs.solve_file(run / "observations.csv", tmp_path / "solve" / "calibration.yaml", online.options)
    assert all(np.array_equal(again.calibration.triads[n].matrix, t.matrix)
               for n, t in result.calibration.triads.items())


def test_recalibration_of_the_run_matches_the_simulators_truth(run, tmp_path):
    import yaml
    truth = yaml.safe_load((run / "sim_truth.yaml").read_text())["triads"]
    result = recalibrate.recalibrate(run, tmp_path / "again")
    for name in ("acc1", "acc2", "acc3", "acc4"):
        # Four STATIC poses fix the accelerometers exactly: the fit is as good as the truth's own model.
        error = np.abs(result.calibration.triads[name].matrix - np.array(truth[name]["matrix"])).max()
        assert error < 5e-3, (name, error)


def test_other_windows_give_another_calibration_of_the_same_run(run, tmp_path):
    online = calibration.load(run / "calibration.yaml")
    result = recalibrate.recalibrate(run, tmp_path / "trimmed", {"trim_start": 0.2})
    recorded = observations.read(run / "observations.csv")
    assert [o.samples for o in result.observations] == [o.samples - 10 for o in recorded]   # 0.2 s at 50 Hz
    assert any(not np.array_equal(result.calibration.triads[n].matrix, t.matrix) for n, t in online.triads.items())
    written = calibration.load(result.calibration_file)
    assert written.source["trim_start_s"] == 0.2 and written.source["bag"].endswith("bag_0.mcap")
