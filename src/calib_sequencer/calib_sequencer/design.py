"""The observation windows a planned run will take, and the uncertainty each triad's calibration will reach from them."""

from __future__ import annotations

import numpy as np
from calib_solver import prediction
from calib_solver.estimator import SolveOptions

from calib_sequencer import plan as plan_module


def windows(plan, mount=None):
    """{kind: [prediction.Window]} of a plan: where and how long each STATIC and ROTATE step averages (a STATIC
    step of a gyro_at_rest procedure for the gyros too)."""
    out = {"accel": [], "gyro": []}
    for planned in plan.steps:
        if planned.kind is None:
            continue
        step = planned.step
        speed = (step.speed_ia, step.speed_oa) if planned.kind == "gyro" else (0.0, 0.0)
        force = None
        if planned.kind == "gyro":
            force = plan_module.mean_specific_force(*planned.window_pose, *speed, step.time, mount)
        out[planned.kind].append(prediction.Window(step.index, planned.kind, np.asarray(planned.reference, dtype=float),
                                                   step.time, tuple(planned.window_pose), speed, force))
        if planned.gyro_reference is not None:
            # gyro_at_rest: the gyros average the same window at rest, against the Earth rate (force: gravity).
            out["gyro"].append(prediction.Window(step.index, "gyro", np.asarray(planned.gyro_reference, dtype=float),
                                                 step.time, tuple(planned.window_pose), (0.0, 0.0),
                                                 np.asarray(planned.reference, dtype=float)))
    return out


def solve_options(procedure, solver_parameters=None, sequencer_options=None):
    """The options the run's solve will use: the solver's parameters, the sequencer's solver_options_yaml
    over them, and earth_rate: ignore when the procedure's references hold the Earth rate (as the sequencer sets)."""
    params = dict(solver_parameters or {})
    defaults = {k: params[k] for k in ("method", "earth_rate", "g_sensitivity", "temperature", "outlier_sigma")
                if k in params}
    if "latitude_deg" in params:
        defaults["latitude"] = params["latitude_deg"]
    if "heading_deg" in params:
        defaults["heading"] = params["heading_deg"]
    options = dict(sequencer_options or {})
    if procedure.latitude is not None:
        options.setdefault("earth_rate", "ignore")
    return SolveOptions.parse(options, source="solver options", defaults=defaults)


def predict(plan, layout, noise, options=SolveOptions()):
    """{triad: TriadCalibration} of nominal observations: the fit's sigmas are the run's predicted 1-sigma.

    A triad whose kind the procedure does not observe is left out."""
    by_kind = windows(plan)
    out = {}
    for name, triad in layout.triads.items():
        if by_kind[triad.kind]:
            out[name] = prediction.predict_triad(name, by_kind[triad.kind], noise, options)
    return out


def as_mounted(predicted, achieved, plan, layout, noise, options=SolveOptions()):
    """The prediction of each triad for its module as the run found it mounted (the achieved fit's nominal
    axes; the layout does not say how a module sits on the board).

    `predict` assumes raw axis i reads true axis i. A module turned on the board (scc4's acc2, acc3, acc4 on
    the simulated unit) has raw x reading true y, say, and a procedure that determines true y worse than true x
    (short.yaml) then determines that raw axis's parameters worse: compared axis by axis, the prediction of
    the unturned module was up to 1.8 times off in both directions.
    """
    by_kind = windows(plan)
    out = dict(predicted)
    for name, triad in predicted.items():
        if name not in achieved or achieved[name].fit.get("nominal_axes") is None:
            continue
        nominal = np.asarray(achieved[name].fit["nominal_axes"], dtype=int)
        if not np.array_equal(nominal, np.asarray(triad.fit.get("nominal_axes", np.eye(3)), dtype=int)):
            out[name] = prediction.predict_triad(name, by_kind[layout.triads[name].kind], noise, options, nominal)
    return out


def _fmt(value):
    return f"{value:.3g}" if np.isfinite(value) else "-"


def text(predicted, noise, layout):
    """The printed prediction: per triad and parameter, the predicted 1-sigma."""
    w = noise.window
    lines = [f"predicted 1-sigma ({noise.source}; frames at {w.frame_rate_hz:g} Hz from {w.internal_rate_hz:g} Hz "
             f"through the firmware's {w.filter_cutoff_hz:g} Hz low-pass: a 5 s window is worth "
             f"{w.effective_frames(5.0):.0f} of its {w.frames(5.0)} frames; per raw axis of a module that sits along "
             f"the unit's axes: a run predicts a turned module again as its fit finds it mounted)"]
    for name, triad in predicted.items():
        units = "g" if layout.triads[name].kind == "accel" else "deg/s"
        rows = prediction.parameter_sigmas(triad.fit, units)
        groups = {}
        for label, sigma, unit in rows:
            group, axis = label.split(" ")
            groups.setdefault((group, unit), []).append(f"{axis} {_fmt(sigma)}")
        parts = [f"{group} [{unit}] " + " ".join(values) for (group, unit), values in groups.items()]
        lines.append(f"  {name}: " + "; ".join(parts))
    return "\n".join(lines)


def table(predicted, achieved, layout):
    """Predicted beside achieved 1-sigma, per triad and parameter (the calibration report's comparison)."""
    lines = [f"{'triad':8} {'parameter':22} {'predicted':>11} {'achieved':>11} {'ratio':>6}"]
    for name, triad in predicted.items():
        if name not in achieved:
            continue
        units = "g" if layout.triads[name].kind == "accel" else "deg/s"
        got = prediction.parameter_sigmas(achieved[name].fit, units)
        for (label, p, unit), (_, a, _) in zip(prediction.parameter_sigmas(triad.fit, units), got):
            ratio = a / p if p > 0 else float("nan")
            lines.append(f"{name:8} {label + ' [' + unit + ']':22} {_fmt(p):>11} {_fmt(a):>11} {ratio:6.2f}")
    return "\n".join(lines)
