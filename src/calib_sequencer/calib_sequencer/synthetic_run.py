"""A synthetic recorded run in the sequencer's layout (run directory, rosbag2/MCAP bag), for tests and benchmarks.

It lives in the sequencer, not in calib_solver: it writes with the sequencer's own recorder, and the
sequencer depends on the solver (never the other way round).

Frames come from a known sensor per triad with correlated noise; the bag is written with the
sequencer's own recorder (calib_sequencer.recorder) and the step events carry the documented
window specs, so recalibration meets exactly what a real run leaves.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pathlib

import numpy as np
import yaml

from autocal_core import kinematics
from calib_solver.estimator import window_mean
from calib_solver.observations import Observation
from calib_solver.synthetic import GYRO_TURNS, SIX_POSES, Sensor

RAW_FRAME_TYPE = "calib_interfaces/msg/RawFrame"
STEP_EVENT_TYPE = "calib_interfaces/msg/StepEvent"


@dataclasses.dataclass
class Window:
    step: int
    kind: str            # accel or gyro
    pose: tuple
    speed: tuple
    frames: int
    gap: int             # frames before the window (moves, settling)


def six_position_plan(static_s=5.0, rotate_s=36.0, rate=10.0, gap_s=2.0, rate_hz=50.0, repeat=1):
    """STATIC at the six poses, ROTATE for the twelve paired turns; `repeat` times."""
    plan, step = [], 1
    for _ in range(repeat):
        for pose in SIX_POSES:
            plan.append(Window(step, "accel", pose, (0.0, 0.0), int(static_s * rate_hz), int(gap_s * rate_hz)))
            step += 1
        for ia, oa, sia, soa in GYRO_TURNS:
            plan.append(Window(step, "gyro", (float(ia), float(oa)), (sia * rate, soa * rate),
                               int(rotate_s * rate_hz), int(gap_s * rate_hz)))
            step += 1
    return plan


def _layout(layout_path):
    text = pathlib.Path(layout_path).read_text()
    data = yaml.safe_load(text)
    names = [f"{f['sensor']}.{f['axis']}" for f in data["fields"]]
    triads = {name: (t["kind"], [names.index(t[a]) for a in "xyz"], [t[a] for a in "xyz"])
              for name, t in data["triads"].items()}
    temps = [k for k, f in enumerate(data["fields"]) if f["kind"] == "temp"]
    return text, data, names, triads, temps


def _rclpy_encoders():
    """CDR exactly as the sequencer records it: rclpy's serialisation of the real message types."""
    from builtin_interfaces.msg import Time
    from calib_interfaces.msg import RawFrame, StepEvent
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header

    def stamp(d):
        return Time(sec=d["sec"], nanosec=d["nanosec"])

    def raw_frame(m):
        return serialize_message(RawFrame(
            header=Header(stamp=stamp(m["header"]["stamp"]), frame_id=m["header"]["frame_id"]),
            sample_counter=m["sample_counter"], receive_stamp=stamp(m["receive_stamp"]),
            field_names=m["field_names"], values=m["values"], lost_frames=m["lost_frames"]))

    def step_event(m):
        fields = {k: v for k, v in m.items() if k != "header"}
        return serialize_message(StepEvent(header=Header(stamp=stamp(m["header"]["stamp"])), **fields))
    return {RAW_FRAME_TYPE: raw_frame, STEP_EVENT_TYPE: step_event}


def write_run(run_dir, layout_path, plan, seed=0, rate_hz=50.0, noise=None, correlation=0.8, serializer="mcap_ros2"):
    """Writes run_dir/bag/ (and procedure.yaml); returns {triad: Sensor} (the truth) and the window specs.

    serializer: `mcap_ros2` (no ROS needed, fast) or `rclpy` (the bytes a real run records)."""
    from mcap_ros2._dynamic import serialize_dynamic
    from calib_sequencer.recorder import Recorder, message_definition

    rng = np.random.default_rng(seed)
    text, layout, names, triads, temps = _layout(layout_path)
    noise = noise or {"accel": 3e-3, "gyro": 0.06}
    sensors = {name: Sensor.random(rng, gain=1.0, bias=0.02 if kind == "accel" else 0.3)
               for name, (kind, _, _) in triads.items()}
    # Triads that share a field (gyro_lo / gyro_hi share x and z) must read the same value: one
    # sensor per field, composed row-wise.
    field_rows = {}
    for name, (kind, idx, _) in triads.items():
        for axis, k in enumerate(idx):
            field_rows.setdefault(k, (name, axis))
    for name, (kind, idx, _) in triads.items():
        s = sensors[name]
        for axis, k in enumerate(idx):
            owner, owner_axis = field_rows[k]
            s.s[axis] = sensors[owner].s[owner_axis]
            s.bias[axis] = sensors[owner].bias[owner_axis]

    run_dir = pathlib.Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    procedure_text = yaml.safe_dump({"name": "synthetic", "steps": [
        {"command": "STATIC" if w.kind == "accel" else "ROTATE", "step": w.step} for w in plan]})
    (run_dir / "procedure.yaml").write_text(procedure_text)
    recorder = Recorder(run_dir / "bag")
    definitions = {t: message_definition(t) for t in (RAW_FRAME_TYPE, STEP_EVENT_TYPE)}
    encode = (_rclpy_encoders() if serializer == "rclpy" else
              {t: serialize_dynamic(t, d)[t] for t, d in definitions.items()})
    recorder.add_topic("/imu/raw_frame", RAW_FRAME_TYPE, definitions[RAW_FRAME_TYPE])
    recorder.add_topic("/calibration/step_events", STEP_EVENT_TYPE, definitions[STEP_EVENT_TYPE])
    recorder.add_metadata("procedure", {"name": "synthetic", "sha256": hashlib.sha256(procedure_text.encode()).hexdigest(),
                                        "text": procedure_text, "source": str(run_dir / "procedure.yaml")})
    recorder.add_metadata("layout", {"path": str(layout_path), "text": text})
    recorder.add_metadata("parameters", {"/calib_sequencer": yaml.safe_dump({"solver_options_yaml": ""})})

    counter = 0
    n_fields = len(names)
    state = np.zeros(n_fields)
    specs = []
    t0_ns = 1_700_000_000_000_000_000

    def emit_frames(count, truth_of_frame):
        nonlocal counter, state
        # AR(1) noise per field, unit variance, like the filtered and decimated frames.
        scale = np.zeros(n_fields)
        for name, (kind, idx, _) in triads.items():
            scale[idx] = noise[kind]
        for j in range(count):
            values = np.zeros(n_fields)
            truth = truth_of_frame(j)
            for name, (kind, idx, _) in triads.items():
                values[idx] = sensors[name].read(truth[kind])
            values[temps] = 25.0 + 0.001 * counter / rate_hz / 60.0
            state = correlation * state + np.sqrt(1 - correlation ** 2) * rng.normal(size=n_fields)
            values = values + scale * state
            stamp = t0_ns + int(counter * 1e9 / rate_hz)
            msg = {"header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "SCC4"},
                   "sample_counter": counter,
                   "receive_stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9},
                   "field_names": names, "values": values.tolist(), "lost_frames": 0}
            recorder.write("/imu/raw_frame", encode[RAW_FRAME_TYPE](msg), stamp)
            counter += 1

    def event(kind, w, observation_yaml=""):
        stamp = t0_ns + int(counter * 1e9 / rate_hz)
        msg = {"header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": ""},
               "event": kind, "index": w.step, "count": len(plan),
               "command": "STATIC" if w.kind == "accel" else "ROTATE", "step_yaml": "",
               "observation_yaml": observation_yaml, "message": "ok" if kind == 1 else ""}
        recorder.write("/calibration/step_events", encode[STEP_EVENT_TYPE](msg), stamp)

    for w in plan:
        event(0, w)
        emit_frames(w.gap, lambda j: {"accel": kinematics.specific_force(*w.pose), "gyro": np.zeros(3)})
        first = counter
        dt = 1.0 / rate_hz

        def truth(j, w=w):
            ia = w.pose[0] + w.speed[0] * (j + 0.5) * dt
            oa = w.pose[1] + w.speed[1] * (j + 0.5) * dt
            return {"accel": kinematics.specific_force(ia, oa),
                    "gyro": kinematics.angular_rate(ia, oa, w.speed[0], w.speed[1])}
        emit_frames(w.frames, truth)
        window = Observation(w.step, w.kind, "", np.zeros(3), np.zeros(3), w.frames, w.frames / rate_hz,
                             pose=w.pose, speed=w.speed)
        spec = {"step": w.step, "kind": w.kind, "first_counter": first, "last_counter": counter - 1,
                "frames": w.frames, "rate_hz": rate_hz, "triads": {}, "pose": list(w.pose)}
        if w.kind == "gyro":
            spec["speed"] = list(w.speed)
            spec["force"] = window_mean(lambda a, o: kinematics.specific_force(a, o), window).tolist()
            reference = window_mean(lambda a, o: kinematics.angular_rate(a, o, w.speed[0], w.speed[1]), window)
        else:
            reference = kinematics.specific_force(*w.pose)
        for name, (kind, idx, fields) in triads.items():
            if kind == w.kind:
                spec["triads"][name] = {"fields": fields, "reference": [float(v) for v in reference]}
        specs.append(spec)
        event(1, w, yaml.safe_dump(spec, sort_keys=False))
    recorder.close()
    return sensors, specs
