"""Benchmark of the planner: a procedure "as good as" a shipped one in every parameter, and its physical duration.

For six_position and multi_rate: `autocal plan --like` (calib_sequencer.planner with the installed rig
file's limits, timing, noise and solver options), the planned procedure's physical duration over the
original's (goal <= 0.6), the worst ratio of predicted 1-sigma planned / original (<= 1 by construction),
and the planner's own run time. With --montecarlo N, the honesty check of the prediction on N
simulated runs of each planned procedure (bench/prediction_montecarlo.py).

    source tools/env.sh && python bench/planner.py [--montecarlo 200] [--keep DIR]
"""

import argparse
import pathlib
import subprocess
import sys
import tempfile
import time

from autocal import planning
from autocal.commands import _limits, _timing
from autocal.rig import default_params_file, load_params
from autocal_core.layout import default_layout_file
from calib_sequencer import planner
from calib_solver import prediction


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--procedures", nargs="+", default=["six_position.yaml", "multi_rate.yaml"])
    parser.add_argument("--montecarlo", type=int, default=0, metavar="N", help="simulated runs per planned procedure")
    parser.add_argument("--keep", metavar="DIR", help="write the planned procedures here")
    args = parser.parse_args()

    params_file = default_params_file()
    params = load_params(params_file)
    limits, timing = _limits(params, params_file), _timing(params, params_file)
    out = pathlib.Path(args.keep or tempfile.mkdtemp(prefix="autocal-plan-"))
    out.mkdir(parents=True, exist_ok=True)
    failed = False
    for name in args.procedures:
        like = planning._like_procedure(name, limits, timing)
        predicted, noise, layout = planning.predict(like, default_layout_file(), params)
        targets = planner.targets_like(predicted, layout)
        options = planning.solve_options(like.procedure, params)
        start = time.monotonic()
        result = planner.plan_procedure(targets, layout, noise, limits, timing, options, like.procedure.latitude,
                                        like.procedure.heading, f"planned_{like.procedure.name}", like=like)
        wall = time.monotonic() - start
        path = out / f"planned_{like.procedure.name}.yaml"
        path.write_text(result.text)
        worst = 0.0
        for triad, wanted in targets.items():
            units = "g" if layout.triads[triad].kind == "accel" else "deg/s"
            got = {label: s for label, s, _ in prediction.parameter_sigmas(result.predicted[triad].fit, units)}
            worst = max(worst, max(got[label] / sigma for label, sigma in wanted.items()))
        ratio = result.plan.physical_minimum / like.physical_minimum
        windows = sum(1 for p in result.plan.steps if p.kind)
        print(f"{like.procedure.name}: physical {like.physical_minimum:.1f} s -> planned {result.plan.physical_minimum:.1f} s "
              f"({windows} windows), ratio {ratio:.3f} (goal <= 0.6); worst predicted sigma planned/original "
              f"{worst:.3f}; planned in {wall:.1f} s ({result.evaluations} evaluations); {path}")
        failed |= worst > 1.0 + 1e-9
        if args.montecarlo:
            bench = pathlib.Path(__file__).with_name("prediction_montecarlo.py")
            done = subprocess.run([sys.executable, str(bench), "--procedure", str(path), "--runs",
                                   str(args.montecarlo)], capture_output=True, text=True)
            print("  " + done.stdout.strip().replace("\n", "\n  "))
            failed |= done.returncode != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
