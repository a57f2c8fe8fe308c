"""The shipped verification procedure uses poses and rates no calibration procedure uses; its acceptance
limits are validated like every procedure field (one issue naming the entry and the allowed range)."""

import math
import pathlib

import yaml
from hypothesis import given, settings, strategies as st

from calib_sequencer.procedure import ProcedureError, parse

PROCEDURES = pathlib.Path(__file__).resolve().parents[1] / "src" / "calib_sequencer" / "procedures"
CALIBRATIONS = ("six_position.yaml", "multi_rate.yaml", "short.yaml")


def _load(name):
    return parse((PROCEDURES / name).read_text(), source=name)


def _poses_and_rates(procedure):
    poses = {(s.pos_ia, s.pos_oa) for s in procedure.steps if s.command == "STATIC"}
    rates = {abs(r) for s in procedure.steps if s.command == "ROTATE" for r in (s.speed_ia, s.speed_oa) if r}
    return poses, rates


def test_the_verification_procedure_is_not_a_calibration_procedure():
    verification = _load("verification.yaml")
    assert verification.acceptance == {"accel_mg": 2.0, "gyro_deg_s": 0.05}
    poses, rates = _poses_and_rates(verification)
    assert any(abs(oa) % 90 == 45 for _, oa in poses)   # tilts at 45 deg
    for name in CALIBRATIONS:
        used_poses, used_rates = _poses_and_rates(_load(name))
        assert not poses & used_poses, name
        assert not rates & used_rates, name


def _with_acceptance(value):
    data = yaml.safe_load((PROCEDURES / "verification.yaml").read_text())
    data["acceptance"] = value
    return yaml.safe_dump(data)


@settings(max_examples=150, deadline=None)
@given(st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=5)),
       st.sampled_from(["accel_mg", "gyro_deg_s", "accel_g", ""]))
def test_a_bad_acceptance_limit_is_one_issue_naming_it(value, key):
    good = (key in ("accel_mg", "gyro_deg_s") and not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value) and value > 0)
    try:
        procedure = parse(_with_acceptance({key: value}), source="v.yaml")
    except ProcedureError as exc:
        assert not good
        assert len(exc.issues) == 1 and exc.issues[0].field.startswith("acceptance")
        assert "\n" not in str(exc.issues[0])
    else:
        assert good and procedure.acceptance == {key: float(value)}
