"""The simulator's fast offline mode: the simulated unit written straight to a run directory, far faster than real time (hours of frames for noise tests and benchmarks).

It lives in the sequencer because it writes with the sequencer's own recorder (rig_sim stays free of the
sequencer, which the table's tests would otherwise loop through).

Same processes as the live simulator (SensorUnit: the error model, the firmware chain, the table's physics at
a standing pose), no pseudo-terminal and no clock: frames go to `RUN/bag/` as calib_interfaces/RawFrame on
/imu/raw_frame (the CDR of the first frame built by mcap_ros2, the others patched with numpy), with the
layout, a procedure record and the truth file `RUN/sim_truth.yaml` (truth `noise`: the IEEE 952 terms).

    python -m calib_sequencer.offline_recording --duration 3h --out runs/noise_3h [--error-model F] [--layout F] [--seed N] [--pose IA OA]
"""

import argparse
import hashlib
import pathlib
import sys
import time

import numpy as np
import yaml

from autocal_core.layout import default_layout_file, load_layout
from rig_sim.error_model import load_error_model
from rig_sim.sensor_unit import SensorUnit, SensorUnitEmulator, StaticTable

RAW_FRAME_TYPE = "calib_interfaces/msg/RawFrame"
START_NS = 1_765_000_000_000_000_000
BLOCK_FRAMES = 20_000


def default_error_model():
    """rig_sim's error_model_noise.yaml: the installed copy, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory("rig_sim"), "config", "error_model_noise.yaml")
    except (ImportError, LookupError):
        return pathlib.Path(__file__).resolve().parents[2] / "rig_sim" / "config" / "error_model_noise.yaml"


def parse_duration(text):
    """Seconds of '3h', '90m', '45s' or a plain number of seconds."""
    text = str(text).strip()
    factor = {"h": 3600.0, "m": 60.0, "s": 1.0}.get(text[-1:], None)
    try:
        value = float(text[:-1]) * factor if factor else float(text)
    except ValueError:
        raise ValueError(f"duration {text!r}: expected a number of seconds or one with h, m or s (3h, 90m)") from None
    if not 0 < value <= 30 * 86400:
        raise ValueError(f"duration {text!r}: must be above 0 and at most 30 days")
    return value


class _FrameCdr:
    """RawFrame CDR for many frames at once: one message serialised, then its counter, stamps and values patched."""

    def __init__(self, layout):
        from mcap_ros2._dynamic import serialize_dynamic
        from calib_sequencer.recorder import message_definition

        self.definition = message_definition(RAW_FRAME_TYPE)
        encode = serialize_dynamic(RAW_FRAME_TYPE, self.definition)[RAW_FRAME_TYPE]
        self.names = [f.name for f in layout.fields if f.log]
        self.columns = [f.index for f in layout.fields if f.log]
        fid = layout.frame_id.decode()
        marker = [float(1000 + i) + 0.25 for i in range(len(self.names))]
        template = encode({"header": {"stamp": {"sec": 11, "nanosec": 22}, "frame_id": fid},
                           "sample_counter": 3333333, "receive_stamp": {"sec": 44, "nanosec": 55},
                           "field_names": self.names, "values": marker, "lost_frames": 0})
        self.template = np.frombuffer(bytes(template), dtype=np.uint8)
        raw = bytes(template)
        self.at_stamp = raw.index(np.array([11, 22], "<i4").tobytes())
        self.at_counter = raw.index(np.array([3333333], "<u8").tobytes())
        self.at_receive = raw.index(np.array([44, 55], "<i4").tobytes())
        self.at_values = raw.index(np.array(marker, "<f8").tobytes())

    def encode(self, counters, values, stamps_ns):
        n = len(counters)
        rows = np.tile(self.template, (n, 1))
        sec = (stamps_ns // 10 ** 9).astype("<i4")
        nsec = (stamps_ns % 10 ** 9).astype("<i4")
        stamp = np.column_stack([sec, nsec]).view(np.uint8)
        rows[:, self.at_stamp:self.at_stamp + 8] = stamp
        rows[:, self.at_receive:self.at_receive + 8] = stamp
        rows[:, self.at_counter:self.at_counter + 8] = np.asarray(counters, "<u8")[:, None].view(np.uint8)
        vals = np.ascontiguousarray(values[:, self.columns], dtype="<f8")
        rows[:, self.at_values:self.at_values + 8 * len(self.columns)] = vals.view(np.uint8)
        return rows


def write_recording(out_dir, duration_s, error_model_file=None, layout_file=None, seed=0, pose=(0.0, 0.0),
                    latitude_deg=49.2, heading_deg=0.0, progress=None, table=None):
    """Writes RUN/bag/ and RUN/sim_truth.yaml for duration_s of frames; returns the run path.

    table: the motion source (anything with axis_motion, e.g. rig_sim.tumble.TumbledTable); default the
    table standing at pose."""
    from calib_sequencer.recorder import Recorder

    out_dir = pathlib.Path(out_dir)
    layout = load_layout(layout_file or default_layout_file())
    model = load_error_model(error_model_file or default_error_model(), layout, seed)
    unit = SensorUnit(layout, model, table if table is not None else StaticTable(*pose), latitude_deg=latitude_deg, heading_deg=heading_deg,
                      seed=seed, start_time=0.0)
    frame_rate = unit.rate_hz / unit.decimation
    total = int(round(duration_s * frame_rate))
    out_dir.mkdir(parents=True, exist_ok=True)
    procedure = yaml.safe_dump({"name": "offline_recording", "duration_s": float(duration_s),
                                "pose": [float(pose[0]), float(pose[1])]}, sort_keys=False)
    (out_dir / "procedure.yaml").write_text(procedure)
    recorder = Recorder(out_dir / "bag", chunk_size=1 << 20, flush_period=1e9)
    cdr = _FrameCdr(layout)
    recorder.add_topic("/imu/raw_frame", RAW_FRAME_TYPE, cdr.definition)
    recorder.add_metadata("procedure", {"name": "offline_recording",
                                        "sha256": hashlib.sha256(procedure.encode()).hexdigest(),
                                        "text": procedure, "source": str(out_dir / "procedure.yaml")})
    recorder.add_metadata("layout", {"path": layout.path, "text": layout.text})
    recorder.add_metadata("parameters", {"/rig_sim": yaml.safe_dump(
        {"error_model_file": str(model.path), "seed": seed, "offline": True}, sort_keys=True)})
    written = 0
    while written < total:
        count = min(BLOCK_FRAMES, total - written)
        counters, values = unit.frames(count)
        stamps = START_NS + np.round((counters + 1) * unit.decimation / unit.rate_hz * 1e9).astype(np.int64)
        rows = cdr.encode(counters, values.astype(np.float64), stamps)
        for row, stamp in zip(rows, stamps.tolist()):
            recorder.write("/imu/raw_frame", row.data, stamp)
        written += count
        if progress:
            progress(written, total)
    recorder.close()
    emulator = SensorUnitEmulator(unit, truth_file=out_dir / "sim_truth.yaml", seed=seed,
                                  truth_extra={"offline": {"duration_s": float(duration_s), "frames": total,
                                                           "frame_rate_hz": frame_rate, "pose": list(pose)}})
    emulator.frames_generated = emulator.frames_sent = total
    emulator.write_truth()
    return out_dir


def write_tumbled(out_dir, poses=36, seed=0, error_model_file=None, layout_file=None, hold_s=4.0,
                  peak_rate_deg_s=40.0, rest_s=15.0):
    """A hand-tumbled recording for the table-free calibration: a rest, then `poses` random orientations.
    The poses (the references) go only into the truth file, never into the bag."""
    from rig_sim.tumble import TumbledTable, random_poses

    table = TumbledTable(random_poses(poses, seed), hold_s, peak_rate_deg_s, rest_s)
    run = write_recording(out_dir, table.duration_s, error_model_file or _scc4_error_model(), layout_file, seed,
                          table=table)
    truth_path = run / "sim_truth.yaml"
    truth = yaml.safe_load(truth_path.read_text())
    truth["tumble"] = {"poses": table.poses.tolist(), "static_spans_s": [[float(a), float(b)] for a, b in table.static_spans()]}
    truth_path.write_text(yaml.safe_dump(truth, sort_keys=False, width=120, default_flow_style=None))
    return run


def _scc4_error_model():
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory("rig_sim"), "config", "error_model_scc4.yaml")
    except (ImportError, LookupError):
        return pathlib.Path(__file__).resolve().parents[2] / "rig_sim" / "config" / "error_model_scc4.yaml"


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m calib_sequencer.offline_recording", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", required=True, metavar="D", help="3h, 90m, 600s or seconds")
    parser.add_argument("--out", required=True, metavar="DIR", help="run directory to write (must not hold a bag)")
    parser.add_argument("--error-model", metavar="F", help="error model (default: rig_sim's error_model_noise.yaml)")
    parser.add_argument("--layout", metavar="F", help="layout (default: scc4)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pose", type=float, nargs=2, default=(0.0, 0.0), metavar=("IA", "OA"))
    parser.add_argument("--tumble", type=int, metavar="POSES",
                        help="instead of standing: a rest, then POSES random orientations held 4 s each "
                             "(error model default: scc4's; --duration is ignored)")
    parser.add_argument("--rest", default="15s", metavar="D",
                        help="with --tumble: the rest before the first orientation (default 15s)")
    args = parser.parse_args(argv)
    try:
        duration = parse_duration(args.duration)
        started = time.monotonic()
        if args.tumble:
            run = write_tumbled(args.out, args.tumble, args.seed, args.error_model, args.layout,
                                rest_s=parse_duration(args.rest))
            duration = yaml.safe_load((run / "procedure.yaml").read_text())["duration_s"]
        else:
            write_recording(args.out, duration, args.error_model, args.layout, args.seed, tuple(args.pose))
    except (ValueError, OSError) as exc:
        print(f"offline_recording: {exc}", file=sys.stderr)
        return 2
    print(f"{args.out}: {duration:.0f} s of frames in {time.monotonic() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
