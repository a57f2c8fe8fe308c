"""The store's subcommands (store import, units, history, export) and the store write at the end of a run."""

import datetime
import importlib.metadata
import pathlib
import socket
import subprocess
import sys

from autocal import rig

STORE_HELP = ("calibration store: an SQLite file or a postgresql:// URL (default: $AUTOCAL_STORE, else "
              "autocal-store.sqlite beside the output root)")


def add_store_option(parser):
    parser.add_argument("--store", metavar="STORE", help=STORE_HELP)


def add_parsers(sub):
    """The parser lines of the store's subcommands."""
    store = sub.add_parser("store", help="the calibration store: import a run directory")
    ssub = store.add_subparsers(dest="store_command", required=True, metavar="ACTION")
    imp = ssub.add_parser("import", help="store a run directory's calibration or verification")
    imp.add_argument("run", metavar="RUN")
    imp.add_argument("--unit", metavar="NAME", help="the unit, when the run directory does not name it")
    add_store_option(imp)

    units = sub.add_parser("units", help="every unit in the store, its last calibration and verification")
    add_store_option(units)

    hist = sub.add_parser("history", help="a unit's calibrations, with bias and scale changes and drift")
    hist.add_argument("unit", metavar="UNIT")
    add_store_option(hist)

    from autocal_store.formats import FORMATS
    exp = sub.add_parser("export", help="the calibration in force at a date in another format")
    exp.add_argument("unit", metavar="UNIT")
    exp.add_argument("--at", metavar="DATE", help="date or time, ISO 8601, UTC unless given (default: now)")
    exp.add_argument("--format", required=True, choices=FORMATS)
    exp.add_argument("--out", metavar="F", help="file to write (calconsts: a directory; default: standard output)")
    exp.add_argument("--imu", metavar="NAME", help="imucal-json: the layout's IMU (default: the first)")
    add_store_option(exp)


def _user_error(message):
    from autocal.commands import UserError
    return UserError(message)


def _output_root(args):
    out = getattr(args, "out", None) if getattr(args, "command", "") in ("calibrate", "verify") else None
    if out:
        return out
    try:
        params = rig.load_params(pathlib.Path(args.params) if getattr(args, "params", None)
                                 else rig.default_params_file())
    except rig.RigConfigError:
        params = {}
    return params.get("calib_sequencer", {}).get("output_root") or "runs"


def open_store(args):
    from autocal_store.store import Store, StoreError, location
    where = location(getattr(args, "store", None), _output_root(args))
    try:
        return Store(where)
    except StoreError as exc:
        raise _user_error(str(exc)) from None


def runs_before(args, unit, kind="calibration"):
    """The unit's calibrations in the store: the simulated unit ages by as many runs (error model run_drift)."""
    with open_store(args) as store:
        return store.count(unit, kind)


def software_version():
    """autocal's version and, in a git checkout, its commit."""
    try:
        version = importlib.metadata.version("autocal")
    except importlib.metadata.PackageNotFoundError:
        version = "0.1.0"
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        if (parent / ".git").exists():
            try:
                commit = subprocess.run(["git", "-C", str(parent), "rev-parse", "--short", "HEAD"],
                                        capture_output=True, text=True, timeout=5).stdout.strip()
            except (OSError, subprocess.SubprocessError):
                commit = ""
            return f"autocal {version}" + (f" ({commit})" if commit else "")
    return f"autocal {version}"


def rig_name(args):
    """The rig as the store records it; a named rig (--rig) first by its name, as the lab knows it."""
    if getattr(args, "sim", False):
        seed = getattr(args, "seed", None)
        what = f"simulated rig (rig_sim{'' if seed is None else f', seed {seed}'})"
    else:
        what = f"{socket.gethostname()}: table {args.table_port}, sensor unit {args.imu_port}"
    return f"{args.rig}: {what}" if getattr(args, "rig", None) else what


def layout_imus(layout_path):
    from autocal_core.layout import load_layout
    layout = load_layout(layout_path)
    return ({name: {"accel": imu.accel, "gyro": imu.gyro} for name, imu in layout.imus.items()},
            float(layout.rate_hz))


def record_run_file(args, run_dir, layout_path, kind="calibration", message=""):
    """run.yaml: what only the command knows (unit, rig, software, the layout's IMUs)."""
    from autocal_store import runs
    imus, rate = layout_imus(layout_path)
    return runs.write_run_file(run_dir, kind=kind, unit=args.unit or ("sim" if args.sim else "unit"),
                               rig=rig_name(args), software=software_version(), layout=str(layout_path),
                               imus=imus, rate_hz=rate,
                               time=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                               message=message)


def store_record(args, run_dir):
    """The run directory into the store, as `autocal store import` does; 0, or 1 when the store refused it."""
    from autocal.commands import UserError
    from autocal_store import runs
    from autocal_store.store import StoreError
    try:
        with open_store(args) as store:
            stored = runs.store_all(store, run_dir)
    except (StoreError, UserError) as exc:  # the run is safe in its directory whatever the store did
        print(f"autocal: the run is in {run_dir} but not in the store: {exc}; store it later with "
              f"`autocal store import {run_dir}`", file=sys.stderr)
        return 1
    for record, _ in stored:
        print(f"store: {record.kind} {record.run} of unit {record.unit} ({record.status}) in {store.display}")
    return 0


def record_run(args, run_dir, layout_path, kind="calibration", message=""):
    """run.yaml into the run directory, then the run into the store (one code path with `store import`)."""
    record_run_file(args, run_dir, layout_path, kind, message)
    return store_record(args, run_dir)


# --- subcommands ---------------------------------------------------------------------------------

def store_import(args):
    from autocal_store import runs
    from autocal_store.store import StoreError
    with open_store(args) as store:
        try:
            stored = runs.store_all(store, args.run, args.unit)
        except StoreError as exc:
            raise _user_error(str(exc)) from None
        for record, added in stored:
            what = "stored" if added else "already in the store"
            print(f"{what}: {record.kind} {record.run} of unit {record.unit} ({record.status}) in {store.display}")
    return 0


def _when(record):
    return record.time[:19].replace("T", " ") if record else "-"


def units(args):
    with open_store(args) as store:
        rows = store.units()
        if not rows:
            print(f"no units in {store.display}")
            return 0
        print(f"{'unit':<16} {'last calibration':<20} {'run':<28} {'status':<8} {'last verification':<20} result")
        for name, cal, ver in rows:
            print(f"{name:<16} {_when(cal):<20} {(cal.run if cal else '-'):<28} {(cal.status if cal else '-'):<8} "
                  f"{_when(ver):<20} {ver.status if ver else '-'}")
    return 0


def history(args):
    from autocal_store import history as hist
    with open_store(args) as store:
        if not store.has_unit(args.unit):
            raise _user_error(f"store {store.display}: no unit {args.unit!r} (units: "
                              f"{', '.join(n for n, _, _ in store.units()) or 'none'})")
        entries = hist.history(store.records(args.unit, with_document=False))
        if not entries:
            print(f"unit {args.unit}: no calibration in {store.display}")
        for entry in entries:
            print(hist.line(entry))
    return 0


def export(args):
    from autocal_store import export as exp
    from autocal_store.store import StoreError, utc_time
    with open_store(args) as store:
        try:
            when = None
            if args.at:
                when = args.at
                # A date alone is the whole day.
                if len(args.at.strip()) == 10:
                    when = args.at.strip() + "T23:59:59.999999+00:00"
                utc_time(when)
            record = store.calibration_at(args.unit, when)
            noise = store.latest(args.unit, "noise", when)
            files = exp.export(record, args.format, imu=args.imu, noise_record=noise)
        except StoreError as exc:
            raise _user_error(str(exc)) from None
        except Exception as exc:
            from autocal_core.calibration import CalibrationError
            if isinstance(exc, CalibrationError):
                raise _user_error(str(exc)) from None
            raise
    if not args.out:
        for name, text in files.items():
            if len(files) > 1:
                print(f"/* --- {name} --- */")
            sys.stdout.write(text)
        return 0
    out = pathlib.Path(args.out)
    if len(files) > 1:
        out.mkdir(parents=True, exist_ok=True)
        targets = {out / name: text for name, text in files.items()}
    else:
        if out.is_dir():
            out = out / next(iter(files))
        targets = {out: next(iter(files.values()))}
    for path, text in targets.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(path)
        print(f"{args.format}: {path} (unit {record.unit}, run {record.run}, {_when(record)})")
    return 0
