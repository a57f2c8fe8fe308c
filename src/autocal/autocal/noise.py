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
    return noise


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
    if result.salvage is not None and result.salvage.damaged:
        print(result.salvage.describe())
    out = _out_dir(run, args.out)
    written = write_outputs(result, out)
    data = result.as_dict()
    for topic, entry in data["streams"].items():
        print(f"{topic}: {entry['messages']} messages, {entry['duration_s']:.0f} s at {entry['rate_hz']:.2f} Hz")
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
    return 0
