"""Benchmark: is the predicted 1-sigma honest? Monte Carlo of simulated runs of a procedure against the prediction.

Each run is generated offline (faster than real time) by the simulated rig's own parts: the ESP301
emulator's motion model (rig_sim.motion, driven by the procedure's plan: the moves, ramps, rates and
stops at the plan's times), the error model drawn with a new seed (rig_sim.error_model: bias, scale,
misalignment, Gauss-Markov bias instability, lever arms, quantisation, white noise per internal
sample) and the firmware chain (rig_sim.sensor_unit.SensorUnit: 5 Hz low-pass, decimation to 50 Hz).
The windows are cut as the sequencer cuts them and averaged by its own code
(calib_solver.observations.observation_from_window), solved with the run's options, and every
parameter's error against the drawn truth is compared with the prediction of `autocal validate`
(calib_sequencer.design). Goal: 93-97 % of the errors inside the predicted 2 sigma.

    source tools/env.sh && python bench/prediction_montecarlo.py [--procedure F] [--runs 200] [--seed 1]
"""

import argparse
import math
import pathlib
import sys
import time

import numpy as np
from ament_index_python.packages import get_package_share_directory

from autocal_core.layout import default_layout_file, load_layout
from calib_sequencer import design
from calib_sequencer import plan as plan_module
from calib_sequencer import procedure as procedure_module
from calib_solver import estimator, prediction
from calib_solver.observations import observation_from_window
from calib_solver.report import shared_axes, truth_errors
from rig_sim import motion
from rig_sim.error_model import load_error_model
from rig_sim.rig import default_error_model_file
from rig_sim.sensor_unit import SensorUnit
from rotary_table import profile
from rotary_table.limits import Limits

BRIDGE = {"accel_noise_g": 0.003, "gyro_noise_deg_s": 0.06, "sensor_noise": ["gyro3=0.14", "acc3=0.005"]}


class _Axis(motion.AxisMotion):
    """An axis that keeps its whole history: the run is planned first and sampled afterwards."""

    def replace_from(self, t, new_pieces):
        keep = [piece for piece in self.pieces if piece.t0 < t]
        if keep:
            keep[-1] = motion.Piece(keep[-1].t0, t, keep[-1].p0, keep[-1].v0, keep[-1].a0)
        self.pieces = keep + list(new_pieces)


class PlannedTable:
    """The two axes as the emulator moves them through a plan (trapezoidal profiles), for SensorUnit."""

    def __init__(self, plan, limits):
        self.axes = {1: _Axis(0.0), 2: _Axis(0.0)}
        self.windows = []          # (planned step, window open time)
        # The sequencer starts a step when the previous one is done, so a move the plan underestimates (back
        # from where a rotation about the same axis stopped) delays every later step, and a window opens only
        # once its move is over.
        late = 0.0
        for ps in plan.steps:
            step, t = ps.step, ps.start + late
            target = None
            if step.command == "HOME":
                target = (0.0, 0.0)
            elif step.command in ("MOVE", "STATIC") or (step.command == "ROTATE" and step.pos_ia is not None):
                target = (step.pos_ia, step.pos_oa)
            move_time = ps.motion
            if step.command == "ROTATE":
                rates = (step.speed_ia, step.speed_oa)
                move_time -= max(profile.stopping_time(r, limits.decel, None) for r in rates)
            if target is not None:
                arrival = t
                for axis, goal in zip((1, 2), target):
                    p, v, _ = self.axes[axis].base_state(t)
                    pieces = motion.plan_move(t, p, v, goal, limits.travel_speed, limits.accel, limits.decel)
                    self.axes[axis].replace_from(t, pieces)
                    arrival = max(arrival, pieces[-1].t0)
                extra = max(0.0, arrival - (t + move_time))
                late += extra
                move_time += extra
            if step.command == "ROTATE":
                t_rate = t + move_time
                for axis, rate in zip((1, 2), rates):
                    if rate:
                        p, v, _ = self.axes[axis].base_state(t_rate)
                        self.axes[axis].replace_from(t_rate, motion.plan_velocity(t_rate, p, v, rate, limits.accel,
                                                                                  limits.decel))
                t_open = t_rate + ps.settle
                t_stop = t_open + step.time + 0.05       # the sequencer cancels once the last frame is in
                for axis, rate in zip((1, 2), rates):
                    if rate:
                        p, v, _ = self.axes[axis].base_state(t_stop)
                        self.axes[axis].replace_from(t_stop, motion.plan_stop(t_stop, p, v, limits.decel))
                self.windows.append((ps, t_open))
            elif step.command == "STATIC":
                self.windows.append((ps, t + move_time + ps.settle))

    def axis_motion(self, axis, t, physical=True):
        return self.axes[axis].states(np.asarray(t, dtype=float))


def simulate(plan, limits, layout, error_model, options, seed, latitude=None, heading=0.0):
    """One run: {triad: TriadCalibration} and {triad: true correction matrix}. The unit stands at 49.2 deg N,
    heading 0 (the simulated rig's default); `latitude`/`heading` are the procedure's, for its references."""
    table = PlannedTable(plan, limits)
    unit = SensorUnit(layout, error_model, table, latitude_deg=49.2, heading_deg=0.0, seed=seed, start_time=0.0)
    count = int(math.ceil((plan.total_time + 1.0) * layout.rate_hz))
    _, values = unit.frames(count)
    frame_times = unit.frame_time(np.arange(count))
    observations = []
    for ps, t_open in table.windows:
        step = ps.step
        first = int(np.searchsorted(frame_times, t_open))
        frames = values[first:first + round(step.time * layout.rate_hz)].astype(float)
        kind = ps.kind
        speed = (step.speed_ia, step.speed_oa) if kind == "gyro" else (0.0, 0.0)
        pose, reference = tuple(ps.window_pose), ps.reference
        if kind == "gyro":
            # The sequencer takes a rotation's reference at the pose the table reports (the plan's is where the
            # previous rotations would have stopped, a few degrees off), as the window opens.
            pose = tuple(float(table.axes[axis].base_state(t_open)[0]) for axis in (1, 2))
            if step.reference is None:
                reference = plan_module.rotation_reference(*pose, *speed, step.time, latitude, heading)
        force = plan_module.mean_specific_force(*pose, *speed, step.time) if kind == "gyro" else None
        for name, triad in layout.triads.items():
            if triad.kind == kind:
                observations.append(observation_from_window(
                    step.index, kind, name, reference, frames[:, list(triad.indices)], layout.rate_hz,
                    pose=pose, speed=speed, force=force))
            elif triad.kind == "gyro" and ps.gyro_reference is not None:
                # gyro_at_rest: the gyros average the same window at rest, against the Earth rate.
                observations.append(observation_from_window(
                    step.index, "gyro", name, ps.gyro_reference, frames[:, list(triad.indices)], layout.rate_hz,
                    pose=tuple(ps.window_pose), speed=(0.0, 0.0), force=ps.reference))
    cal = estimator.solve(observations, options)
    truth = {name: error_model.correction(name) for name in cal.triads}
    return cal.triads, truth


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--procedure", default=str(pathlib.Path(
        get_package_share_directory("calib_sequencer"), "procedures", "six_position.yaml")))
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    limits = Limits()
    proc = procedure_module.load(args.procedure, limits)
    plan = plan_module.validate(proc, limits)
    layout = load_layout(default_layout_file())
    noise = prediction.from_bridge(layout, BRIDGE)
    options = design.solve_options(proc, {"earth_rate": "pairing"})
    predicted = design.predict(plan, layout, noise, options)
    model_file = default_error_model_file(default_layout_file())

    shared = shared_axes(layout)
    inside, inside_reported, total = 0, 0, 0
    z_reported, z_predicted = [], []    # each physical estimate once (shared_axes), as the truth rule counts them
    runs_beyond_rule = 0
    by_class = {}
    ratios = []
    start = time.monotonic()
    for run in range(args.runs):
        seed = args.seed * 100000 + run
        model = load_error_model(model_file, layout, seed=seed)
        triads, truth = simulate(plan, limits, layout, model, options, seed, proc.latitude, proc.heading or 0.0)
        run_z = []
        # Each triad predicted for its module as the fit found it mounted (scc4's acc2-acc4 are turned).
        mounted = design.as_mounted(predicted, triads, plan, layout, noise, options)
        for name, fitted in triads.items():
            pred = {e["parameter"]: e["sigma"] for e in truth_errors(mounted[name], truth[name])}
            for entry in truth_errors(fitted, truth[name]):
                sigma_p = pred[entry["parameter"]]
                z = entry["error"] / sigma_p
                if (name, entry["axis"]) not in shared:
                    run_z.append(abs(entry["error"]) / entry["sigma"])
                    z_predicted.append(abs(z))
                ok = abs(z) <= 2.0
                inside += ok
                inside_reported += abs(entry["error"]) <= 2.0 * entry["sigma"]
                total += 1
                key = f"{predicted[name].kind} {entry['parameter'].split(' ')[0]}"
                hits, n, far = by_class.get(key, (0, 0, 0))
                by_class[key] = (hits + ok, n + 1, far + (abs(entry["error"]) > 3.0 * entry["sigma"]))
                ratios.append(entry["sigma"] / sigma_p)
        z_reported += run_z
        runs_beyond_rule += sum(z > 3.0 for z in run_z) > 2 or max(run_z) > 4.5
    wall = time.monotonic() - start
    print(f"procedure {proc.name}: {args.runs} simulated runs ({wall:.0f} s), {total} parameter errors")
    print(f"inside the predicted 2 sigma: {100.0 * inside / total:.1f} % (goal 93-97 %)")
    print(f"inside the reported 2 sigma:  {100.0 * inside_reported / total:.1f} %")
    print(f"reported / predicted sigma: median {np.median(ratios):.3f}, 5-95 % {np.percentile(ratios, 5):.3f}.."
          f"{np.percentile(ratios, 95):.3f}")
    z_reported, z_predicted = np.asarray(z_reported), np.asarray(z_predicted)
    print(f"beyond 3 sigma, each estimate once ({z_reported.size}): reported {100.0 * np.mean(z_reported > 3):.2f} %, "
          f"predicted {100.0 * np.mean(z_predicted > 3):.2f} % (normal: 0.27 %); beyond 4.5 reported "
          f"{np.sum(z_reported > 4.5)}; runs beyond the truth rule (> 2 beyond 3 sigma or one beyond 4.5): "
          f"{runs_beyond_rule} of {args.runs}")
    print("inside the predicted 2 sigma, and beyond the reported 3 sigma, by kind and parameter:")
    for key, (hits, n, far) in sorted(by_class.items()):
        print(f"  {key:24} {100.0 * hits / n:5.1f} % of {n}; beyond the reported 3 sigma {100.0 * far / n:.2f} %")
    return 0 if 93.0 <= 100.0 * inside / total <= 97.0 else 1


if __name__ == "__main__":
    sys.exit(main())
