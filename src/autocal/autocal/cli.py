"""The autocal command line: a calibration from one line, the solver and validator alone, manual table controls."""

import argparse
import os
import signal
import sys

from autocal import commands, console, noise, record, store_commands, verify
from autocal.rig import add_rig_option

# The solver's methods (calib_solver.estimator.METHODS), named here so --help needs no numpy.
METHOD_CHOICES = ("sensor_model", "correction")
METHOD_HELP = ("sensor_model: weighted least squares of the sensor model raw = S true + b (default); "
               "correction: the source's least squares of the correction true = M [raw; 1]")


def _parser():
    parser = argparse.ArgumentParser(
        prog="autocal", description="Automatic calibration of inertial sensors on a two-axis rotary table.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    cal = sub.add_parser("calibrate", help="run a calibration procedure on the simulated or the real rig")
    where = cal.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="start the simulated rig (no hardware)")
    where.add_argument("--imu-port", metavar="P", help="serial port of the sensor unit (real rig)")
    where.add_argument("--attach", action="store_true",
                       help="run on a graph already running in this ROS domain (autocal up, here or on another "
                       "machine of the lab): start no node")
    cal.add_argument("--table-port", metavar="P", help="serial port of the ESP301 (real rig)")
    cal.add_argument("--procedure", metavar="F", help="procedure file (default: the six-position procedure)")
    cal.add_argument("--layout", metavar="F", help="layout file of the sensor unit (default: the rig file's)")
    cal.add_argument("--params", metavar="F", help="rig parameter file (default: the installed config/rig.yaml)")
    cal.add_argument("--out", metavar="DIR", help="root of the run directories (default: ./runs)")
    cal.add_argument("--unit", metavar="NAME", help="name of the unit under calibration (default: sim or unit)")
    add_rig_option(cal)
    cal.add_argument("--seed", type=int, help="simulated rig: seed of the error model and the noise")
    store_commands.add_store_option(cal)

    cal.add_argument("--table-free", action="store_true",
                     help="the table_free procedure (36 random orientations; default --procedure), then the "
                          "table-free calibration of the run beside the table method's")

    verify.add_parser(sub)
    store_commands.add_parsers(sub)

    up = sub.add_parser("up", help="start the rig's node graph and keep it running (for table/live)")
    where = up.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="start the simulated rig")
    where.add_argument("--imu-port", metavar="P")
    up.add_argument("--table-port", metavar="P")
    up.add_argument("--layout", metavar="F")
    up.add_argument("--params", metavar="F")
    add_rig_option(up)

    solve = sub.add_parser("solve", help="the solver alone on an observation file")
    solve.add_argument("observations", metavar="OBSERVATIONS.csv")
    solve.add_argument("--out", metavar="FILE", help="calibration file to write (default: beside the CSV)")
    solve.add_argument("--method", choices=METHOD_CHOICES, help=METHOD_HELP)

    recal = sub.add_parser("recalibrate", help="offline recalibration from a recorded run")
    recal.add_argument("run", metavar="RUN_OR_BAG")
    recal.add_argument("--out", metavar="DIR", help="directory for the new calibration (default: RUN/recalibrated)")
    recal.add_argument("--trim", type=float, metavar="S",
                       help="seconds dropped at each end of every averaging window")
    recal.add_argument("--method", choices=METHOD_CHOICES, help=METHOD_HELP)
    recal.add_argument("--earth-rate", choices=("known", "pairing", "ignore"), help="how Earth rate is handled")
    recal.add_argument("--latitude", type=float, metavar="DEG")
    recal.add_argument("--heading", type=float, metavar="DEG")
    recal.add_argument("--g-sensitivity", action="store_true", help="fit the gyros' sensitivity to acceleration")
    recal.add_argument("--temperature", action="store_true", help="fit a linear temperature term of bias")
    recal.add_argument("--table-free", action="store_true",
                       help="from the recording's static poses alone (|a| = g, gyro integrated between poses), "
                            "without the table's references (default out: RUN/table_free)")
    recal.add_argument("--topic", action="append", metavar="T", help="with --table-free: a sensor_msgs/Imu topic")

    rec = sub.add_parser("recover", help="salvage a damaged or cut-short recording into a clean, indexed bag")
    rec.add_argument("run", metavar="RUN_OR_BAG")
    rec.add_argument("--out", metavar="DIR", help="bag directory to write (default: bag_recovered/ beside the bag)")

    noise.add_parser(sub)
    record.add_parser(sub)

    val = sub.add_parser("validate", help="validate a procedure and print its planned duration")
    val.add_argument("procedure", metavar="PROCEDURE")
    val.add_argument("--params", metavar="F", help="rig parameter file whose table limits apply")
    val.add_argument("--noise", metavar="F", help="noise.yaml for the predicted 1-sigma (default: the bridge's "
                                                  "noise parameters)")

    plan = sub.add_parser("plan", help="design the shortest procedure that reaches target 1-sigma")
    target = plan.add_mutually_exclusive_group(required=True)
    target.add_argument("--target", metavar="FILE", help="YAML of target 1-sigma per kind and parameter")
    target.add_argument("--like", metavar="PROCEDURE", help="as good as this procedure in every parameter")
    plan.add_argument("--params", metavar="F", help="rig parameter file (table limits, noise, solver options)")
    plan.add_argument("--noise", metavar="F", help="noise.yaml (default: the bridge's noise parameters)")
    plan.add_argument("--out", metavar="F", default="procedure.yaml", help="procedure file to write "
                                                                         "(default: procedure.yaml)")

    table = sub.add_parser("table", help="manual controls of a running table node")
    add_rig_option(table)
    tsub = table.add_subparsers(dest="table_command", required=True, metavar="ACTION")
    tsub.add_parser("home", help="drive both axes to zero")
    move = tsub.add_parser("move", help="move to a pose")
    move.add_argument("ia", type=float, metavar="IA", help="inner axis angle, deg")
    move.add_argument("oa", type=float, metavar="OA", help="outer axis angle, deg")
    move.add_argument("--speed", type=float, default=0.0, metavar="S", help="deg/s (default: travel speed)")
    rotate = tsub.add_parser("rotate", help="turn at constant rates")
    rotate.add_argument("ria", type=float, metavar="RIA", help="inner axis rate, deg/s")
    rotate.add_argument("roa", type=float, metavar="ROA", help="outer axis rate, deg/s")
    rotate.add_argument("--time", type=float, default=0.0, metavar="T", help="s (default: until Ctrl-C)")
    tsub.add_parser("stop", help="stop every axis at once")
    tsub.add_parser("state", help="print the table's state")

    lab = sub.add_parser("lab-profile", help="write the Fast DDS profile of a lab: unicast discovery of the listed "
                         "peers on one interface, no multicast (select it with AUTOCAL_DDS_PROFILE)")
    lab.add_argument("--interface", required=True, metavar="IF", help="the network interface every socket binds")
    lab.add_argument("--peer", action="append", default=[], metavar="ADDR",
                     help="IPv4 address of another machine of the lab (repeat for each)")
    lab.add_argument("--out", metavar="F", help="profile file to write (default: fastdds_lab.xml)")

    console.add_parser(sub)

    live = sub.add_parser("live", help="live view of the sensor fields marked show")
    add_rig_option(live)
    live.add_argument("--layout", metavar="F", help="layout file (default: the installed scc4 layout)")
    live.add_argument("--all", action="store_true", help="every field, not only those marked show")
    live.add_argument("--frames", type=int, metavar="N", help="print N frames, then end (default: until Ctrl-C)")
    return parser


def main(argv=None):
    args = _parser().parse_args(argv)
    # SIGTERM ends the command the way Ctrl-C does: the table is stopped before exit. SIGINT too, always: a
    # command started in a script's background job inherits SIGINT ignored, and Python leaves it so, so
    # `kill -INT` would not stop a table it drives.
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return commands.run(args)
    except commands.UserError as exc:
        print(f"autocal: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("autocal: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (`| head`): nothing left to say.
        sys.stdout = open(os.devnull, "w")
        return 0


def entry():
    """The autocal executable: main(), then the exit without Python's teardown of its modules.

    Everything the command wrote is closed by then (files, the store, the nodes it started and their
    threads); the teardown of the numerical modules and of DDS alone took 0.5 to 1 s of every command
    on a busy machine.
    """
    code = main()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):
            pass
    os._exit(0 if code is None else code if isinstance(code, int) else 1)


if __name__ == "__main__":
    entry()
