"""The imu_bridge node: the sensor unit's serial frames as sensor_msgs/Imu, temperatures, raw frames and diagnostics."""

import math
import pathlib
import struct
import threading
import time

import numpy as np
import rclpy
from calib_interfaces.msg import RawFrame
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import Imu, Temperature
from std_srvs.srv import Trigger

from autocal_core import teardown
from autocal_core.layout import LayoutError, default_layout_file, load_layout
from autocal_core.params import Param, declare
from imu_bridge.corrections import CalibrationError, CalibrationMismatch, load_corrections, store_corrections
from imu_bridge.decoder import FrameDecoder
from imu_bridge.range_switch import RangeSwitch
from imu_bridge.serial_link import OPEN, SerialLink
from imu_bridge.serialized import imu_template, raw_frame_template, temperature_template
from imu_bridge.timestamps import SampleClock

G = 9.80665  # m/s^2 per g (docs/contracts.md)
_STAMP, _DOUBLE, _UINT64 = struct.Struct("<iI"), struct.Struct("<d"), struct.Struct("<Q")
RAD = math.pi / 180.0


def _split(seconds):
    """Seconds as (sec, nanosec) of builtin_interfaces/Time."""
    ns = int(round(seconds * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


PARAMS = (
    Param("port", "/dev/ttyUSB0", "serial port of the sensor unit (device or stable symlink)"),
    Param("baud", 921600, "serial baud rate", (1200, 12_000_000)),
    Param("layout_file", "", "layout YAML of the frames; empty: the installed share/autocal_core/layouts/scc4.yaml"),
    Param("calibration_file", "", "calibration YAML of calib_solver; empty: no calibrated imu/<imu>/data"),
    Param("calibration_unit", "", "unit whose calibration in force comes from the calibration store "
          "(instead of calibration_file)"),
    Param("store", "", "calibration store for calibration_unit: SQLite file or postgresql:// URL; "
          "empty: $AUTOCAL_STORE, else autocal-store.sqlite beside ./runs"),
    Param("frame_id_prefix", "", "prepended to every frame_id of the layout's IMUs"),
    Param("frame_ids", [""], "per-IMU frame_id overrides, 'imu=frame_id' (default: the layout's frame_id)"),
    Param("qos", "reliable", "QoS of the published streams: reliable, or sensor_data (best effort, as "
          "rclpy's qos_profile_sensor_data)"),
    Param("rate_hz", 0.0, "the unit's frame rate for the time stamps' first guess; 0: the layout's rate_hz",
          (0.0, 100_000.0)),
    Param("accel_noise_g", 0.003, "accelerometer noise, g RMS per sample (covariance diagonal)", (0.0, 10.0),
          old="accel_noise"),
    Param("gyro_noise_deg_s", 0.06, "gyro noise, deg/s RMS per sample (covariance diagonal)", (0.0, 100.0),
          old="gyro_noise"),
    Param("sensor_noise", [""], "per-sensor noise overrides, 'sensor=rms' in the field's units"),
    Param("noise_file", "", "noise.yaml of autocal noise: each field's measured white noise per sample for the "
          "covariances (before sensor_noise and the *_noise_* figures); empty: none"),
    Param("reconnect_min_s", 0.2, "first back-off before reopening a lost port, s", (0.01, 10.0)),
    Param("reconnect_max_s", 5.0, "longest back-off before reopening a lost port, s", (0.01, 60.0)),
    Param("confirm_silence_s", 0.0005, "silence after a frame that proves its length when no next header "
          "follows yet, s", (0.0001, 0.1)),
    Param("reader_priority", 0, "SCHED_FIFO priority (1-99) of the thread that reads the port and publishes "
          "the frames; 0: normal scheduling (needs CAP_SYS_NICE or an rtprio limit, see docs/lab.md)", (0, 99)),
    Param("diagnostics_period_s", 1.0, "period of /diagnostics, s", (0.05, 60.0)),
    Param("queue_depth", 100, "publisher history depth", (1, 10_000)),
    Param("publish_temperature", True, "publish imu/temperature/<sensor>"),
    Param("temperature_decimation", 1, "publish temperatures every n-th frame", (1, 100_000)),
    Param("publish_raw_frame", True, "publish imu/raw_frame (every field marked log)"),
    Param("range_switch_low", "", "low-range gyro triad whose differing axes switch (empty: off), e.g. gyro_lo"),
    Param("range_switch_high", "", "high-range triad that takes over near saturation, e.g. gyro_hi"),
    Param("range_switch_threshold", 90.0, "low-range magnitude (frame units) at which the high range takes over",
          (0.001, 1e6)),
    Param("range_switch_hysteresis", 10.0, "the low range returns below threshold - hysteresis", (0.0, 1e6)),
)


QOS_CHOICES = ("reliable", "sensor_data")


class _ImuStream:
    """One sensor_msgs/Imu publisher with its message, serialised once and patched per frame."""

    def __init__(self, publisher, frame_id, accel_variance, gyro_variance):
        self.publisher = publisher
        msg = Imu()
        msg.header.frame_id = frame_id
        msg.orientation_covariance[0] = -1.0  # REP-145: no orientation estimate
        cov = [0.0] * 9
        cov[0], cov[4], cov[8] = accel_variance
        msg.linear_acceleration_covariance = cov
        cov = [0.0] * 9
        if gyro_variance is None:
            cov[0] = -1.0  # no gyro in this IMU: angular velocity not reported
        else:
            cov[0], cov[4], cov[8] = gyro_variance
        msg.angular_velocity_covariance = cov
        template = imu_template(msg)
        self._data = template.data
        self._stamp = (template.slots["stamp"].packer.pack_into, template.slots["stamp"].offset)
        self._accel = (template.slots["accel"].packer.pack_into, template.slots["accel"].offset)
        self._gyro = (template.slots["gyro"].packer.pack_into, template.slots["gyro"].offset)

    def publish(self, stamp, accel, gyro):
        buf = bytearray(self._data)
        self._stamp[0](buf, self._stamp[1], *stamp)
        self._accel[0](buf, self._accel[1], accel[0] * G, accel[1] * G, accel[2] * G)
        if gyro is not None:
            self._gyro[0](buf, self._gyro[1], gyro[0] * RAD, gyro[1] * RAD, gyro[2] * RAD)
        self.publisher.publish(bytes(buf))


class ImuBridge(Node):
    """Reads the sensor unit's frames from a serial port and publishes them per the layout."""

    def __init__(self):
        super().__init__("imu_bridge")
        self._declare_parameters()
        p = self._params()
        self.layout = load_layout(p["layout_file"] or default_layout_file())
        self.decoder = FrameDecoder(self.layout)
        self.clock_model = SampleClock(p["rate_hz"] or self.layout.rate_hz)
        self.calibration_status = "none"
        corrections = self._load_calibration(p["calibration_file"], p["calibration_unit"], p["store"])
        self.range_switch = self._make_range_switch(p)
        self._high_indices = self.layout.triads[self.range_switch.high].indices if self.range_switch else None
        if p["qos"] not in QOS_CHOICES:
            raise ValueError(f"qos {p['qos']!r}: allowed {', '.join(QOS_CHOICES)}")
        self.qos = QoSProfile(depth=p["queue_depth"], history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.RELIABLE if p["qos"] == "reliable"
                              else ReliabilityPolicy.BEST_EFFORT)
        self.frame_ids = self._frame_ids(p)
        self._calibrated_publishers = {}
        self._streams = None  # (IMU streams, corrections), swapped whole on a reload
        self._build_streams(p, self.qos, corrections)
        self._reload_lock = threading.Lock()
        self.create_service(Trigger, "~/reload_calibration", self._on_reload)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.diagnostics = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self._lock = threading.Lock()
        self._last_diag = (time.monotonic(), 0, 0, 0)
        self._last_frame_time = None
        self._latencies = []
        self.link = SerialLink(
            p["port"], p["baud"], self._on_data, on_open=self._on_open, on_idle=self._on_idle,
            min_backoff_s=p["reconnect_min_s"], max_backoff_s=max(p["reconnect_min_s"], p["reconnect_max_s"]),
            confirm_s=p["confirm_silence_s"], log=self._log, priority=p["reader_priority"])
        self.create_timer(p["diagnostics_period_s"], self._publish_diagnostics)
        self.link.start()
        self.get_logger().info(
            f"layout {self.layout.path} ({self.layout.frame_id.decode()}, {self.layout.frame_length}-byte frames, "
            f"IMUs {', '.join(self.layout.imus)}), port {p['port']}, calibration: {self.calibration_status}")

    # --- parameters -------------------------------------------------------------------------------
    def _declare_parameters(self):
        self._values = declare(self, PARAMS)

    def _params(self):
        return {p.name: self.get_parameter(p.name).value for p in PARAMS}

    def _read_calibration(self, path, unit="", store=""):
        """(corrections, where they came from): a calibration file, or the unit's calibration in force in the
        store; ({}, "none") for neither. Raises CalibrationError / CalibrationMismatch."""
        if not path and not unit:
            return {}, "none"
        if path and unit:
            raise CalibrationError(f"calibration_file {path} and calibration_unit {unit}: give one of them")
        if unit:
            corrections, path = store_corrections(unit, store, self.layout)
        else:
            corrections = load_corrections(path, self.layout)
        return corrections, f"{path} ({', '.join(corrections)})"

    def _load_calibration(self, path, unit="", store=""):
        try:
            corrections, self.calibration_status = self._read_calibration(path, unit, store)
        except (CalibrationError, CalibrationMismatch) as exc:
            self.calibration_status = f"refused: {exc}"
            self.get_logger().error(f"calibration refused, publishing raw data only: {exc}")
            return {}
        return corrections

    def _frame_ids(self, p):
        """frame_id of every IMU: the frame_ids override, else the layout's, with frame_id_prefix before it."""
        overrides = {}
        for entry in p["frame_ids"]:
            if not entry:
                continue
            name, sep, frame = entry.partition("=")
            if not sep or not frame.strip() or name.strip() not in self.layout.imus:
                raise ValueError(f"frame_ids entry {entry!r}: allowed 'imu=frame_id' with imu one of "
                                 f"{', '.join(self.layout.imus)}")
            overrides[name.strip()] = frame.strip()
        return {name: p["frame_id_prefix"] + overrides.get(name, imu.frame_id) for name, imu in self.layout.imus.items()}

    # --- a new calibration while running --------------------------------------------------------------
    def _reload(self, changes=None):
        """Loads the calibration the parameters name (with `changes` applied: name -> new value) and swaps it
        in between two frames; (ok, message).

        The reader thread takes the streams and corrections as one tuple per frame, so every frame is
        published whole with the old or the new calibration: none is lost or half corrected. A refused
        file (or store entry) leaves the calibration in force.
        """
        p = {**self._params(), **(changes or {})}
        with self._reload_lock:
            try:
                corrections, status = self._read_calibration(p["calibration_file"], p["calibration_unit"], p["store"])
            except (CalibrationError, CalibrationMismatch) as exc:
                self.get_logger().error(f"calibration refused, the one in force stays: {exc}")
                return False, f"refused: {exc}"
            self._build_streams(p, self.qos, corrections)
            self.calibration_status = status
            self.get_logger().info(f"calibration in force: {status}")
            return True, status

    def _on_reload(self, request, response):
        response.success, response.message = self._reload()
        return response

    def _on_set_parameters(self, parameters):
        changes = {q.name: q.value for q in parameters if q.name in ("calibration_file", "calibration_unit", "store")}
        if not changes:
            return SetParametersResult(successful=True)
        ok, message = self._reload(changes)
        return SetParametersResult(successful=ok, reason="" if ok else message)

    def _make_range_switch(self, p):
        if not p["range_switch_low"]:
            return None
        try:
            switch = RangeSwitch(self.layout, p["range_switch_low"], p["range_switch_high"],
                                 p["range_switch_threshold"], p["range_switch_hysteresis"])
        except ValueError as exc:
            self.get_logger().error(f"parameter range_switch_*: {exc}; range switching off")
            return None
        return switch

    def _noise(self, p):
        """Noise RMS per field index, in the field's units."""
        by_kind = {"accel": p["accel_noise_g"], "gyro": p["gyro_noise_deg_s"]}
        by_sensor = {}
        for entry in p["sensor_noise"]:
            if not entry:
                continue
            name, _, value = entry.partition("=")
            try:
                by_sensor[name.strip()] = float(value)
            except ValueError:
                self.get_logger().error(f"parameter sensor_noise: {entry!r} is not 'sensor=rms'; ignored")
        sensors = {f.sensor for f in self.layout.fields}
        for name in by_sensor.keys() - sensors:
            self.get_logger().error(f"parameter sensor_noise: {name!r} is not a sensor of the layout "
                                    f"({', '.join(sorted(sensors))}); ignored")
        measured = {}
        if p["noise_file"]:
            from imu_noise.noise_file import NoiseFileError, field_noise_rms
            try:
                measured = field_noise_rms(p["noise_file"])
                self.get_logger().info(f"covariances from {p['noise_file']} ({len(measured)} fields)")
            except NoiseFileError as exc:
                self.get_logger().error(f"parameter noise_file: {exc}; the configured noise figures are used")
        return [measured.get(f.name, by_sensor.get(f.sensor, by_kind.get(f.kind, 0.0))) for f in self.layout.fields]

    # --- publishers ---------------------------------------------------------------------------------
    def _calibrated_publisher(self, imu, qos):
        """imu/<imu>/data's publisher, made at the first calibration that covers the IMU and kept after."""
        if imu.name not in self._calibrated_publishers:
            self._calibrated_publishers[imu.name] = self.create_publisher(Imu, f"imu/{imu.name}/data", qos)
        return self._calibrated_publishers[imu.name]

    def _build_streams(self, p, qos, corrections):
        """The IMU streams for `corrections`, swapped in as one tuple (the reader reads it once per frame)."""
        layout, noise = self.layout, self._noise(p)
        switch = self.range_switch
        first = self._streams is None

        def variance(triad, scale, extra=None):
            """Covariance diagonal in SI: the fields' noise, plus the calibration's residual when given."""
            indices = layout.triads[triad].indices
            return tuple((noise[i] ** 2 + (extra[a] ** 2 if extra else 0.0)) * scale ** 2
                         for a, i in enumerate(indices))

        imu_streams = []
        for n, imu in enumerate(layout.imus.values()):
            frame_id = self.frame_ids[imu.name]
            # The raw stream does not depend on the calibration: made once, kept on a reload.
            raw = self._streams[0][n][3] if not first else _ImuStream(
                self.create_publisher(Imu, f"imu/{imu.name}/data_raw", qos), frame_id, variance(imu.accel, G),
                variance(imu.gyro, RAD) if imu.gyro else None)
            calibrated = None
            triads = [imu.accel] + ([imu.gyro] if imu.gyro else [])
            if corrections:
                missing = [t for t in triads if t not in corrections]
                if missing:
                    self.get_logger().warning(f"calibration has no triad {', '.join(missing)}: "
                                              f"no imu/{imu.name}/data")
                else:
                    a_cal, g_cal = corrections[imu.accel], corrections.get(imu.gyro)
                    calibrated = _ImuStream(
                        self._calibrated_publisher(imu, qos), frame_id, variance(imu.accel, G, a_cal.rms_residual),
                        variance(imu.gyro, RAD, g_cal.rms_residual) if g_cal else None)
            imu_streams.append((imu, layout.triads[imu.accel].indices,
                                layout.triads[imu.gyro].indices if imu.gyro else None, raw, calibrated))
        if switch is not None and corrections and switch.low in corrections and switch.high not in corrections:
            self.get_logger().warning(f"calibration has no triad {switch.high}: calibrated data of {switch.low} "
                                      "stays on the low range")
        self._streams = (imu_streams, corrections)
        if first:
            self._build_side_streams(p, qos)

    def _build_side_streams(self, p, qos):
        """Temperatures and raw frames: made once, no calibration in them."""
        layout = self.layout
        self.temperature_streams = []
        if p["publish_temperature"]:
            frames = {}
            for imu in layout.imus.values():
                for triad in (imu.accel, imu.gyro):
                    for name in layout.triads[triad].fields if triad else ():
                        frames.setdefault(layout.field(name).sensor, self.frame_ids[imu.name])
            fallback = next(iter(frames.values()), p["frame_id_prefix"] + "imu_link")
            for index, token in layout.temperature_names().items():
                msg = Temperature()
                msg.header.frame_id = frames.get(layout.fields[index].sensor, fallback)
                template = temperature_template(msg)
                self.temperature_streams.append(
                    (index, self.create_publisher(Temperature, f"imu/temperature/{token}", qos), template.data,
                     template.slots["stamp"].offset, template.slots["temperature"].offset))
        self.temperature_decimation = p["temperature_decimation"]

        self.raw_publisher = None
        if p["publish_raw_frame"]:
            self.raw_publisher = self.create_publisher(RawFrame, "imu/raw_frame", qos)
            self.raw_indices = [f.index for f in layout.fields if f.log]
            msg = RawFrame()
            msg.header.frame_id = layout.frame_id.decode("ascii")
            msg.field_names = [layout.fields[i].name for i in self.raw_indices]
            self.raw_template = raw_frame_template(msg, len(self.raw_indices))
            self.raw_all = len(self.raw_indices) == len(layout.fields)

    # --- the reader thread --------------------------------------------------------------------------
    def _log(self, level, text):
        # One call site per severity: rclpy refuses a call site that changes severity.
        if level == "info":
            self.get_logger().info(text)
        elif level == "warn":
            self.get_logger().warning(text)
        else:
            self.get_logger().error(text)

    def _on_open(self):
        with self._lock:
            self.decoder.reset()

    def _on_idle(self, now):
        with self._lock:
            # Silence right after a frame proves its length; a frame held for its counter gap is
            # released when no next frame comes.
            frames = self.decoder.idle()
            if self._last_frame_time is not None and now - self._last_frame_time > 3 * self.clock_model.period:
                frames += self.decoder.flush()
        self._publish_frames(frames)
        return False

    def _on_data(self, data, now):
        with self._lock:
            frames = self.decoder.feed(data, now)
            waiting = self.decoder.awaiting_confirmation
        if frames:
            self._last_frame_time = now
            self._publish_frames(frames)
        return waiting

    def _publish_frames(self, frames):
        try:
            for frame in frames:
                self._publish(frame)
                # From the read of the frame's last byte to its last message published.
                self._latencies.append(time.time() - frame.receive_time)
        except Exception as exc:  # noqa: BLE001 - e.g. publishing during shutdown: log, keep reading
            if rclpy.ok(context=self.context):
                self.get_logger().error(f"publishing frame failed: {exc!r}")

    def _publish(self, frame):
        values = frame.values
        stamp = _split(self.clock_model.stamp(frame.counter, frame.receive_time))
        switch = self.range_switch
        axes = switch.update(values) if switch is not None else ()
        hi = self._high_indices
        imu_streams, cal = self._streams  # one read: the whole frame with one calibration
        for imu, a_idx, g_idx, raw, calibrated in imu_streams:
            accel = (values[a_idx[0]], values[a_idx[1]], values[a_idx[2]])
            gyro = None
            if g_idx is not None:
                gyro = (values[g_idx[0]], values[g_idx[1]], values[g_idx[2]])
            g_raw = gyro
            if axes and imu.gyro == switch.low:
                g_raw = RangeSwitch.merge(gyro, (values[hi[0]], values[hi[1]], values[hi[2]]), axes)
            raw.publish(stamp, accel, g_raw)
            if calibrated is not None:
                g_cal = None
                if gyro is not None:
                    g_cal = cal[imu.gyro].apply_xyz(*gyro)
                    if axes and imu.gyro == switch.low and switch.high in cal:
                        g_cal = RangeSwitch.merge(
                            g_cal, cal[switch.high].apply_xyz(values[hi[0]], values[hi[1]], values[hi[2]]), axes)
                calibrated.publish(stamp, cal[imu.accel].apply_xyz(*accel), g_cal)
        if self.temperature_streams and frame.counter % self.temperature_decimation == 0:
            for index, publisher, data, stamp_at, value_at in self.temperature_streams:
                buf = bytearray(data)
                _STAMP.pack_into(buf, stamp_at, *stamp)
                _DOUBLE.pack_into(buf, value_at, values[index])
                publisher.publish(bytes(buf))
        if self.raw_publisher is not None:
            t = self.raw_template
            slots = t.slots
            buf = bytearray(t.data)
            _STAMP.pack_into(buf, slots["stamp"].offset, *stamp)
            _STAMP.pack_into(buf, slots["receive_stamp"].offset, *_split(frame.receive_time))
            _UINT64.pack_into(buf, slots["counter"].offset, frame.counter)
            _UINT64.pack_into(buf, slots["lost"].offset, self.decoder.lost_frames)
            if "values" in slots:
                slots["values"].packer.pack_into(
                    buf, slots["values"].offset, *(values if self.raw_all else [values[i] for i in self.raw_indices]))
            self.raw_publisher.publish(bytes(buf))

    # --- diagnostics --------------------------------------------------------------------------------
    def _publish_diagnostics(self):
        stats = self.decoder.stats
        now = time.monotonic()
        t0, frames0, lost0, rejected0 = self._last_diag
        rate = (stats.frames - frames0) / (now - t0) if now > t0 else 0.0
        self._last_diag = (now, stats.frames, stats.lost_frames, stats.rejected_frames)
        link = self.link
        if link.state != OPEN:
            level, message = DiagnosticStatus.ERROR, f"port {link.state}: {link.last_error or 'opening'}"
        elif stats.frames == frames0:
            level, message = DiagnosticStatus.WARN, "no frames"
        elif stats.lost_frames > lost0 or stats.rejected_frames > rejected0:
            level, message = DiagnosticStatus.WARN, "frames lost or rejected"
        elif self.calibration_status.startswith("refused"):
            level, message = DiagnosticStatus.WARN, "calibration refused"
        else:
            level, message = DiagnosticStatus.OK, "streaming"
        latencies, self._latencies = self._latencies, []
        values = {
            "port": link.port, "port_state": link.state, "last_error": link.last_error,
            "reconnects": link.reconnects, "frame_rate_hz": f"{rate:.2f}", "frames": stats.frames,
            "lost_frames": stats.lost_frames, "resyncs": stats.resyncs, "rejected_frames": stats.rejected_frames,
            "crc_failures": stats.crc_failures, "checksum": "CRC-16/CCITT-FALSE" if self.layout.crc else "none",
            "skipped_bytes": stats.skipped_bytes, "counter_resets": stats.counter_resets,
            "bytes_read": link.bytes_read, "layout": self.layout.path, "calibration": self.calibration_status,
            "sample_period_s": f"{self.clock_model.period:.9f}", "late_arrivals": self.clock_model.late_arrivals,
            "reader_scheduling": link.scheduling,
        }
        if latencies:
            values["latency_ms_median"] = f"{1e3 * float(np.median(latencies)):.3f}"
            values["latency_ms_p99"] = f"{1e3 * float(np.percentile(latencies, 99)):.3f}"
        if self.range_switch is not None:
            values["range_switches"] = self.range_switch.switches
        status = DiagnosticStatus(level=level, name="imu_bridge: sensor link", message=message,
                                  hardware_id=link.port,
                                  values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics.publish(array)

    def destroy_node(self):
        self.link.stop()
        return super().destroy_node()


def main(args=None):
    rclpy.init(args=args)  # installs the SIGINT and SIGTERM handlers: spin() then ends
    try:
        node = ImuBridge()
    except (LayoutError, ValueError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        # Start-up configuration: refused with what was wrong, no traceback.
        what = "layout" if isinstance(exc, LayoutError) else "parameter"
        rclpy.logging.get_logger("imu_bridge").fatal(f"{what} refused: {exc}")
        rclpy.try_shutdown()
        raise SystemExit(2) from None
    try:
        teardown.spin(lambda: rclpy.spin(node))
    finally:
        node.link.stop()    # the port is closed first
        teardown.finish("imu_bridge", [node])
    teardown.leave()
