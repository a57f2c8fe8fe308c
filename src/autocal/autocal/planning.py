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


def comparison(plan, outcome, params, calibration):
    """Predicted (`outcome`: predict's predicted, noise, layout) beside achieved 1-sigma, each triad predicted
    for its module as the fit found it mounted (calib_sequencer.design.as_mounted)."""
    from calib_sequencer import design
    from calib_solver.estimator import SolveError
    predicted, noise, layout = outcome
    try:
        mounted = design.as_mounted(predicted, calibration.triads, plan, layout, noise,
                                    solve_options(plan.procedure, params))
    except SolveError as exc:
        raise PlanningError(f"{plan.procedure.source}: no prediction for the modules as mounted: {exc}") from None
    return design.table(mounted, calibration.triads, layout)


def _like_procedure(name, limits, timing):
    """The plan of the --like procedure: a path, or the name of a shipped one (six_position.yaml)."""
    from calib_sequencer.plan import check
    from calib_sequencer.procedure import procedure_path
    path = procedure_path(name)
    if not pathlib.Path(path).is_file():
        raise PlanningError(f"{name}: no such procedure file (nor a shipped procedure of that name)")
    plan, issues = check(str(path), limits, timing)
    if issues:
        lines = "\n  ".join(str(issue) for issue in issues)
        raise PlanningError(f"invalid procedure {path}:\n  {lines}")
    return plan


def _targets(args, layout, params, noise_file, params_file, limits, timing):
    """(targets, latitude, heading, name, description, like plan or None) of `autocal plan`."""
    from autocal_core.yamlfile import InputError, load_yaml
    from calib_sequencer import planner
    if args.like:
        like = _like_procedure(args.like, limits, timing)
        predicted, _, _ = predict(like, layout.path, params, noise_file, params_file)
        proc = like.procedure
        return (planner.targets_like(predicted, layout), proc.latitude, proc.heading, f"planned_{proc.name}",
                f"as good as {proc.name} in every parameter", like)
    try:
        data = load_yaml(pathlib.Path(args.target), "target file")
    except InputError as exc:
        raise PlanningError(str(exc)) from None
    try:
        targets = planner.targets_from_mapping(data, layout, args.target)
    except planner.PlanError as exc:
        raise PlanningError(str(exc)) from None
    name = data.get("name") if isinstance(data.get("name"), str) and data.get("name") else "planned"
    return (targets, data.get("latitude"), data.get("heading"), name,
            data.get("description") or f"the targets of {args.target}", None)


def plan_command(args, params, params_file, limits, timing, layout_path):
    """autocal plan: writes the shortest procedure found that reaches the targets, and says how it compares."""
    from calib_sequencer import design, planner
    from calib_sequencer.procedure import parse
    layout, noise = noise_figures(layout_path, params, args.noise, params_file)
    targets, latitude, heading, name, description, like = _targets(args, layout, params, args.noise, params_file,
                                                                   limits, timing)
    # The options of the run the procedure is for (earth_rate: ignore when it gives a latitude).
    probe = parse(f"name: {name}\ntime_limit: 1\n" + (f"latitude: {latitude}\n" if latitude is not None else "")
                  + "steps: [{command: HOME}]\n", limits=limits)
    options = solve_options(probe, params)
    try:
        result = planner.plan_procedure(targets, layout, noise, limits, timing, options, latitude, heading, name,
                                        description, like=like)
    except planner.PlanError as exc:
        raise PlanningError(f"no procedure planned: {exc}") from None
    out = pathlib.Path(args.out)
    try:
        out.write_text(result.text)
    except OSError as exc:
        raise PlanningError(f"{out}: cannot write the procedure ({exc.strerror})") from None
    plan = result.plan
    windows = sum(1 for p in plan.steps if p.kind)
    line = (f"{out}: {name}, {len(plan.steps)} steps ({windows} windows), physical duration "
            f"{plan.physical_minimum:.1f} s")
    if like is not None:
        line += (f"; {like.procedure.name}: {like.physical_minimum:.1f} s, ratio "
                 f"{plan.physical_minimum / like.physical_minimum:.3f}")
    print(line)
    print(design.text(result.predicted, noise, layout))
    return 0
