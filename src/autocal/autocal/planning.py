"""Procedure design on the command line: the predicted uncertainty of a procedure (validate, calibrate) and `autocal plan`."""

import pathlib

import yaml

from autocal import rig


class PlanningError(RuntimeError):
    """Input of a prediction or a plan that cannot be used; one line naming the file and the entry."""


def _bridge_parameters(params):
    """The bridge's noise parameters: its shipped defaults (config/imu_bridge.yaml), the rig file's over them."""
    merged = {}
    try:
        shipped = yaml.safe_load(rig.share_file("imu_bridge", "config", "imu_bridge.yaml").read_text()) or {}
        merged.update(shipped.get("imu_bridge", {}).get("ros__parameters", {}))
    except (OSError, LookupError, yaml.YAMLError):
        pass
    merged.update(params.get("imu_bridge", {}))
    return merged


def noise_figures(layout_path, params, noise_file=None, params_file="rig file"):
    """The noise figures of the prediction: a noise.yaml when given, else the bridge's parameters."""
    from autocal_core.layout import load_layout
    from calib_solver import prediction
    layout = load_layout(layout_path)
    try:
        if noise_file:
            return layout, prediction.load_noise(noise_file, layout)
        return layout, prediction.from_bridge(layout, _bridge_parameters(params),
                                              source=f"noise: the bridge's parameters ({params_file})")
    except prediction.NoiseError as exc:
        raise PlanningError(str(exc)) from None


def solve_options(procedure, params):
    """The run's solve options (the solver's parameters, the sequencer's solver_options_yaml, the Earth rate)."""
    from calib_sequencer import design
    from calib_solver.estimator import SolveError
    text = params.get("calib_sequencer", {}).get("solver_options_yaml") or ""
    try:
        extra = yaml.safe_load(text) or {} if text else {}
        return design.solve_options(procedure, params.get("calib_solver", {}), extra)
    except (SolveError, yaml.YAMLError) as exc:
        raise PlanningError(f"solver options of the rig file: {exc}") from None


def predict(plan, layout_path, params, noise_file=None, params_file="rig file"):
    """(predicted {triad: TriadCalibration}, noise, layout) of a validated plan."""
    from calib_sequencer import design
    from calib_solver.estimator import SolveError
    layout, noise = noise_figures(layout_path, params, noise_file, params_file)
    try:
        predicted = design.predict(plan, layout, noise, solve_options(plan.procedure, params))
    except SolveError as exc:
        raise PlanningError(f"{plan.procedure.source}: no prediction: {exc}") from None
    return predicted, noise, layout


def prediction_text(plan, layout_path, params, noise_file=None, params_file="rig file"):
    from calib_sequencer import design
    predicted, noise, layout = predict(plan, layout_path, params, noise_file, params_file)
    return design.text(predicted, noise, layout)


def comparison_text(plan, layout_path, params, calibration, params_file="rig file"):
    """Predicted beside achieved 1-sigma of a finished calibration."""
    from calib_sequencer import design
    predicted, _, layout = predict(plan, layout_path, params, None, params_file)
    return design.table(predicted, calibration.triads, layout)
