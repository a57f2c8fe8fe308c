"""The solver on real recordings (imucal's Ferraris sessions: real noise, misalignment and bias).

Done when: static poses at |a| = 1 g within 0.5 % and full hand turns at 360 deg within 1 %
after calibration, and the scale/misalignment block agrees with imucal's Ferraris method.
"""

import csv
import json
import pathlib

import numpy as np
import pytest

from calib_solver.estimator import SolveOptions, solve
from calib_solver.sections import observations_from_sections

# A copy of imucal's example data (MIT), kept in the repository: see data/imucal/PROVENANCE.md.
DATA = pathlib.Path(__file__).resolve().parent / "data" / "imucal"
STATIC = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")
TURNS = ("x_rot", "y_rot", "z_rot")
G = 9.80665


def _annotated():
    """Raw counts, 204.8 Hz, sections labelled per row."""
    parts = {}
    with open(DATA / "annotated_session.csv") as f:
        for row in csv.DictReader(f):
            parts.setdefault(row["part"], []).append(
                [float(row[k]) for k in ("acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z")])
    return {k: np.array(v) for k, v in parts.items()}, 204.8


def _ferraris_example():
    """Physical units (m/s^2 -> g here, deg/s), 102.4 Hz, sections from the list file."""
    with open(DATA / "example_ferraris_session.csv") as f:
        rows = np.array([[float(r[k]) for k in ("acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z")]
                         for r in csv.DictReader(f)])
    rows[:, :3] /= G
    sections = json.loads((DATA / "example_ferraris_session_list.json").read_text())
    return {k: rows[v["start"]:v["end"]] for k, v in sections.items()}, 102.4


SESSIONS = {"annotated_counts": _annotated, "example_physical": _ferraris_example}


@pytest.fixture(scope="module", params=sorted(SESSIONS))
def session(request):
    parts, rate = SESSIONS[request.param]()
    obs = observations_from_sections({k: (parts[k][:, :3], parts[k][:, 3:]) for k in STATIC},
                                     {k: (parts[k][:, :3], parts[k][:, 3:]) for k in TURNS}, rate)
    return request.param, parts, rate, obs


def test_static_poses_are_one_g_within_half_a_percent(session):
    name, parts, rate, obs = session
    cal = solve(obs)
    acc = cal.triads["acc"]
    raw_norms = []
    for label in STATIC:
        samples = acc.apply(parts[label][:, :3])
        assert abs(np.linalg.norm(samples.mean(axis=0)) - 1.0) < 0.005, (name, label)
        assert abs(np.median(np.linalg.norm(samples, axis=1)) - 1.0) < 0.005, (name, label)
        raw_norms.append(np.linalg.norm(parts[label][:, :3].mean(axis=0)))
    # The raw readings were not already there: the calibration did the work.
    assert np.ptp(raw_norms) / np.mean(raw_norms) > 0.01
    # Hand-placed poses are not exactly +-1 g on one axis: residuals of a few mg remain.
    assert acc.fit["max_abs_residual"].max() < 0.01


@pytest.mark.parametrize("g_sensitivity", [False, True])
def test_full_hand_turns_are_360_degrees_within_one_percent(session, g_sensitivity):
    name, parts, rate, obs = session
    cal = solve(obs, SolveOptions(g_sensitivity=g_sensitivity))
    gyro, acc = cal.triads["gyro"], cal.triads["acc"]
    for k, label in enumerate(TURNS):
        force = acc.apply(parts[label][:, :3]) if g_sensitivity else None
        rates = gyro.apply(parts[label][:, 3:], force=force)
        angle = rates.sum(axis=0) / rate
        assert abs(abs(angle[k]) - 360.0) < 3.6, (name, label, angle)
        assert abs(np.linalg.norm(angle) - 360.0) < 3.6, (name, label, angle)
    for label in STATIC:   # at rest the calibrated gyro reads (nearly) nothing
        force = acc.apply(parts[label][:, :3]) if g_sensitivity else None
        assert np.abs(gyro.apply(parts[label][:, 3:], force=force).mean(axis=0)).max() < 0.05, (name, label)


def test_scale_and_misalignment_agree_with_imucal_ferraris(session):
    from imucal import FerrarisCalibration, FerrarisSignalRegions
    name, parts, rate, obs = session
    turn_sign = np.sign([o.reference[k] for k, o in zip(range(3), [o for o in obs if o.kind == "gyro_angle"])])
    assert np.all(turn_sign == turn_sign[0])   # the three turns of a session go the same way
    regions = FerrarisSignalRegions(
        **{f"acc_{k}": parts[k][:, :3] for k in STATIC + TURNS},
        **{f"gyr_{k}": parts[k][:, 3:] for k in STATIC + TURNS})
    info = FerrarisCalibration(grav=1.0, expected_angle=360.0 * turn_sign[0]).compute(
        regions, rate, from_acc_unit="a.u.", from_gyr_unit="a.u.")
    theirs = np.linalg.inv(info.R_a) @ np.linalg.inv(info.K_a)   # true = theirs @ (raw - b_a)
    ours = solve(obs).triads["acc"]
    # docs/estimation.md: the scale/misalignment block agrees, the bias column differs (2 vs 6 poses).
    assert np.abs(ours.matrix[:, :3] @ np.linalg.inv(theirs) - np.eye(3)).max() < 2e-3
    our_bias = -np.linalg.inv(ours.matrix[:, :3]) @ ours.matrix[:, 3]
    scale = np.abs(np.diag(np.linalg.inv(theirs))).mean()
    assert np.abs(our_bias - info.b_a).max() < 0.01 * scale
