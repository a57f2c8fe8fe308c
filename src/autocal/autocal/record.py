"""`autocal record --duration D`: a plain recording of the rig (every topic, the table where it stands), for `autocal noise`."""

import argparse
import pathlib
import tempfile

import yaml

from autocal.commands import UserError


def add_parser(sub):
    rec = sub.add_parser("record", help="a plain recording of the rig for a duration (the table does not move)")
    where = rec.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="the simulated rig")
    where.add_argument("--imu-port", metavar="P", help="serial port of the sensor unit (real rig)")
    rec.add_argument("--table-port", metavar="P", help="serial port of the ESP301 (real rig)")
    rec.add_argument("--duration", required=True, metavar="D", help="how long: 3h, 90m, 600s or seconds")
    rec.add_argument("--layout", metavar="F")
    rec.add_argument("--params", metavar="F")
    rec.add_argument("--out", metavar="DIR", help="root of the run directories (default: ./runs)")
    rec.add_argument("--unit", metavar="NAME")
    rec.add_argument("--seed", type=int)
    return rec


def parse_duration(text):
    """Seconds of '3h', '90m', '45s' or a plain number of seconds; UserError otherwise."""
    text = str(text).strip()
    factor = {"h": 3600.0, "m": 60.0, "s": 1.0}.get(text[-1:])
    try:
        value = float(text[:-1]) * factor if factor else float(text)
    except ValueError:
        raise UserError(f"--duration {text!r}: expected seconds or a number with h, m or s (3h, 90m, 600s)") from None
    if not 1.0 <= value <= 7 * 86400:
        raise UserError(f"--duration {text!r}: must be between 1 s and 7 days")
    return value


def record(args):
    from autocal import commands

    duration = parse_duration(args.duration)
    work = pathlib.Path(tempfile.mkdtemp(prefix="autocal-record-"))
    procedure = work / "record.yaml"
    # One WAIT: the sequencer records every topic while nothing moves (no HOME, no observation).
    procedure.write_text(yaml.safe_dump({"name": "record", "time_limit": duration + 120.0,
                                         "steps": [{"command": "WAIT", "time": duration,
                                                    "note": "plain recording"}]}, sort_keys=False))
    calibrate_args = argparse.Namespace(**vars(args), procedure=str(procedure), table_free=False)
    return commands.calibrate(calibrate_args)
