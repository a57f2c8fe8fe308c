"""`autocal noise RUN_OR_BAG [--topic T ...] [--out DIR]`: the Allan deviation and IEEE Std 952 terms of a recording's IMU axes."""

import pathlib
import time

from autocal.commands import UserError


def add_parser(sub):
    noise = sub.add_parser("noise", help="noise characterisation (Allan deviation, IEEE 952 terms) of a recording")
    noise.add_argument("run", metavar="RUN_OR_BAG", help="an autocal run, a rosbag2 directory or an .mcap file")
    noise.add_argument("--topic", action="append", metavar="T",
                       help="a sensor_msgs/Imu topic or /imu/raw_frame (repeatable; default: an autocal run's raw "
                            "frames, else every sensor_msgs/Imu topic)")
    noise.add_argument("--out", metavar="DIR", help="directory of noise.yaml, imu.yaml, noise.html "
                                                    "(default: RUN/noise, or beside the bag)")
    noise.add_argument("--store", metavar="STORE", help="calibration store the result goes into (SQLite file or "
                       "postgresql:// URL; default: $AUTOCAL_STORE; neither: not stored)")
    noise.add_argument("--unit", metavar="NAME", help="the unit the recording is of, for the store (default: an "
                       "autocal run's own, from its run.yaml)")
    return noise


# Per-axis figures in the store, in the triad's units (g, deg/s) as its calibrations are: SI / factor.
_STORED = {"white_noise": "noise_density", "bias_instability": "bias_instability", "random_walk": "random_walk"}
_UNITS = {"accel": ("g", 9.80665), "gyro": ("deg/s", 3.141592653589793 / 180.0)}


def store_triads(data):
    """noise.yaml's data as the store's triads: {triad: {kind, units, noise_density: [x, y, z], ...}}.

    An axis without a fit (too short a recording) is None in each list.
    """
    triads = {}
    for stream in data["streams"].values():
        for group, axes in stream["groups"].items():
            kinds = {e["kind"] for e in axes.values()}
            if len(kinds) != 1 or next(iter(kinds)) not in _UNITS or set(axes) != {"x", "y", "z"}:
                continue
            kind = next(iter(kinds))
            units, factor = _UNITS[kind]
            entry = {"kind": kind, "units": units, "rate_hz": stream["rate_hz"], "duration_s": stream["duration_s"]}
            for term, key in _STORED.items():
                entry[key] = [None if "error" in axes[a] else axes[a][term]["si"]["value"] / factor for a in "xyz"]
                entry[f"{key}_sigma"] = [None if "error" in axes[a] else axes[a][term]["si"]["sigma"] / factor
                                         for a in "xyz"]
            triads.setdefault(group, entry)
    return triads


def _store(args, run, data):
    """The result into the calibration store, when one is named (--store, AUTOCAL_STORE)."""
    import datetime
    import os

    import yaml
    if not (args.store or os.environ.get("AUTOCAL_STORE")):
        return
    from autocal_store.store import Store, StoreError, location
    unit = args.unit
    info = (run if run.is_dir() else run.parent) / "run.yaml"
    if not unit and info.is_file():
        unit = (yaml.safe_load(info.read_text()) or {}).get("unit")
    if not unit:
        raise UserError(f"{run}: no unit for the store: name it with --unit (the recording has no run.yaml)")
    triads = store_triads(data)
    if not triads:
        raise UserError(f"{run}: no triad with a noise fit to store")
    now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    try:
        store = Store(location(args.store))
        store.add_noise(unit, run.name, now, triads, run_directory=str(run.resolve()), document=data)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    print(f"stored: noise of unit {unit} in {store.where}")


def _out_dir(run, out):
    if out:
        return pathlib.Path(out)
    run = pathlib.Path(run)
    base = run if run.is_dir() else run.parent
    return base / "noise"


def noise(args):
    from autocal_core.recording import RecordingError
    from imu_noise.noise import analyse
    from imu_noise.outputs import write_outputs

    run = pathlib.Path(args.run)
    if not run.exists():
        raise UserError(f"{run}: no such run directory or bag")
    started = time.monotonic()
    try:
        result = analyse(run, args.topic)
    except RecordingError as exc:
        raise UserError(str(exc)) from None
    except ValueError as exc:            # a recording without a rest long enough (imu_noise.rest)
        raise UserError(f"{run}: {exc}") from None
    if result.salvage is not None and result.salvage.damaged:
        print(result.salvage.describe())
    out = _out_dir(run, args.out)
    written = write_outputs(result, out)
    data = result.as_dict()
    for topic, entry in data["streams"].items():
        print(f"{topic}: {entry['messages']} messages, {entry['duration_s']:.0f} s at {entry['rate_hz']:.2f} Hz"
              + (f" (the recording moves: its longest rest, {entry['rest_s'][0]:.1f} s to {entry['rest_s'][1]:.1f} s)"
                 if "rest_s" in entry else ""))
        for group, axes in entry["groups"].items():
            for axis, e in axes.items():
                if "error" in e:
                    print(f"  {group}.{axis}: {e['error']}")
                    continue
                terms = "  ".join(f"{e[k]['name']} {e[k]['datasheet']['value']:.4g} +/- "
                                  f"{e[k]['datasheet']['sigma']:.2g} {e[k]['datasheet']['unit']}"
                                  for k in ("white_noise", "bias_instability", "random_walk"))
                print(f"  {group}.{axis} ({e['field']}): {terms}")
    print(f"wrote {', '.join(str(p) for p in written)} in {time.monotonic() - started:.1f} s")
    _store(args, run, data)
    return 0
