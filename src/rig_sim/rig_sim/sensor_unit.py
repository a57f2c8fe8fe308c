"""The simulated sensor unit: frames of the layout from the table's real motion, through the error model and the firmware chain, on a pseudo-terminal.

Core (no I/O): `SensorUnit(layout, error_model, table, ...)` makes internal samples at the
model's rate from the table's motion (`table.axis_motion(axis, times, physical=True)`, the
Esp301Emulator or a `StaticTable`), filters and decimates them into frames, and encodes frames
(8 x 0xFF, frame_id, float32 LE counter, one float32 LE per field; a layout's crc field gets the
frame's CRC-16, autocal_core.crc).
Emulator: `SensorUnitEmulator(unit, link_path=None, faults=LinkFaults(), truth_file=None)` paces
the frames in real time (time.monotonic, the ESP301 emulator's clock), writes them to a pty
(served at link_path as a symlink when given), injects link faults and keeps the truth file.
"""

import datetime
import os
import pathlib
import threading
import time
from dataclasses import asdict, dataclass

import numpy as np
import yaml

from autocal_core.crc import seal_rows
from autocal_core.layout import SYNC
from rig_sim.firmware import FirmwareChain
from rig_sim.iir import lfilter
from rig_sim.physics import TablePhysics
from rig_sim.pty_link import PtyEmulator

TRUTH_FORMAT = "autocal-rig-truth/1"
FAULT_KINDS = ("flipped_bytes", "dropped_frames", "truncated_frames", "garbage_inserts", "ff_runs", "reconnects")
FAULT_LOG_LENGTH = 1000
# A real unit sends each frame at its time whatever its host does; this process sends when it gets the CPU.
# Behind by more than MAX_SEND_LAG_S, it makes the frames it owes (the firmware's filter runs on) but sends
# none of them until it is within CAUGHT_UP_S of its time again (`late_frames`; the bridge counts them lost).
# A short stall only delays frames, as before; a long one cannot leave the stream seconds behind for good.
# Seen at load 18 before: frames written up to 12 s late, the bridge's stamps (the frames' earliest arrivals)
# seconds off, and windows that averaged the previous pose: a calibration 50 sigma off that ended in success.
MAX_SEND_LAG_S = 1.0
CAUGHT_UP_S = 0.05


class StaticTable:
    """A table standing at a pose (deg): the motion source when no ESP301 emulator drives the unit."""

    def __init__(self, inner=0.0, outer=0.0):
        self.angles = {1: float(inner), 2: float(outer)}

    def axis_motion(self, axis, t, physical=True):
        t = np.asarray(t, dtype=float)
        zeros = np.zeros_like(t)
        return zeros + self.angles.get(axis, 0.0), zeros, zeros


@dataclass
class LinkFaults:
    """Link faults on the frame stream, each a probability per frame (reconnect_down_s: how long the port stays away)."""

    flipped_bytes: float = 0.0      # one byte of the frame XORed with a random non-zero value
    dropped_frames: float = 0.0     # the frame is not sent (its counter is skipped)
    truncated_frames: float = 0.0   # only the first 1..n-1 bytes of the frame are sent
    garbage_inserts: float = 0.0    # 1..32 random bytes before the frame
    ff_runs: float = 0.0            # a run of 1..24 bytes 0xFF before the frame
    reconnects: float = 0.0         # the port closes and comes back (same link) after reconnect_down_s
    reconnect_down_s: float = 0.5

    def __post_init__(self):
        for name in FAULT_KINDS:
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"link fault {name}: {value!r} is not a probability per frame in [0, 1]")
        if not 0.0 <= self.reconnect_down_s <= 60.0:
            raise ValueError(f"reconnect_down_s: {self.reconnect_down_s!r} not in [0, 60] s")


def frame_events(fault_log):
    """(counter, kind) of each frame a truth file's fault_log names: a late_frames run gives each of its frames."""
    for event in fault_log:
        for offset in range(int(event.get("frames", 1))):
            yield event["counter"] + offset, event["kind"]


class _Channels:
    """One sensor's constant arrays, prepared once for the per-block arithmetic."""

    def __init__(self, sensor, reference_c):
        axes = sensor.axes
        self.sensor = sensor
        self.kind = sensor.kind
        self.fields = sensor.fields
        self.k = sensor.sensitivity()[axes]            # (c, 3)
        self.bias = sensor.bias[axes]
        self.noise = sensor.noise_rms[axes]
        self.bias_tc = sensor.bias_tc[axes]
        self.scale_tc = sensor.scale_tc[axes]
        self.g_sensitivity = sensor.g_sensitivity[axes] if np.any(sensor.g_sensitivity) else None
        self.lever_arm = sensor.lever_arm_m if np.any(sensor.lever_arm_m) else None
        self.thermal = bool(np.any(self.bias_tc) or np.any(self.scale_tc))
        self.reference_c = reference_c
        self.instability = sensor.instability_sigma
        self.tau = sensor.instability_tau_s
        self.random_walk = sensor.random_walk[axes]
        self.flicker = sensor.flicker[axes]
        self.flicker_band_s = sensor.flicker_band_s
        self.flicker_bank = None       # made by the unit (its rng, its frame interval)
        self.flicker_block = -1        # the last frame-interval block the bank was stepped to
        self.flicker_value = None
        self.gm_state = np.zeros(len(axes))
        self.rw_state = np.zeros(len(axes))


class SensorUnit:
    """The unit's signal generator: true inputs from the table, the error model, the firmware chain."""

    def __init__(self, layout, error_model, table, inner_axis=1, outer_axis=2, latitude_deg=49.2,
                 heading_deg=0.0, mount=None, seed=0, start_time=None):
        self.layout = layout
        self.model = error_model
        self.table = table
        self.inner_axis, self.outer_axis = int(inner_axis), int(outer_axis)
        self.physics = TablePhysics(latitude_deg, heading_deg, mount)
        self.latitude_deg, self.heading_deg = latitude_deg, heading_deg
        self.mount = self.physics.mount
        fw = error_model.firmware
        self.rate_hz = fw.internal_rate_hz
        self.decimation = fw.decimation
        self.chain = FirmwareChain(fw.filter_cutoff_hz, fw.internal_rate_hz, fw.decimation)
        self.rng = np.random.default_rng([int(seed), 7])
        self.start_time = time.monotonic() if start_time is None else float(start_time)
        self.next_sample = 0
        self.next_counter = 0
        self._counter_base = 0          # the frame counter on the wire counts from here (restart_counter)
        self.channels = [_Channels(s, error_model.temperature.reference_c) for s in error_model.sensors.values()]
        self.temperature_fields = [(s.temperature_field, s.temperature_offset_c)
                                   for s in error_model.sensors.values() if s.temperature_field is not None]
        # A temp field no sensor claims reads the unit's temperature.
        claimed = {index for index, _ in self.temperature_fields}
        self.temperature_fields += [(f.index, 0.0) for f in layout.fields if f.kind == "temp" and f.index not in claimed]
        self.field_count = len(layout.fields)
        self.header = SYNC + layout.frame_id

    # -- time ---------------------------------------------------------------------------
    def sample_time(self, index):
        return self.start_time + index / self.rate_hz

    def frame_time(self, counter):
        """Monotonic time of the last internal sample of a frame (when the firmware can send it)."""
        return self.sample_time((counter + 1) * self.decimation - 1)

    # -- signals ------------------------------------------------------------------------
    def true_inputs(self, times):
        """(specific force (n,3) g at the unit's origin, rate (n,3) deg/s, angular accel, rate without Earth)."""
        if isinstance(self.table, StaticTable) and len(times) > 1:
            # A standing table: the inputs of one instant hold for all (the offline recordings' hours).
            return tuple(np.repeat(v[:1], len(times), axis=0) for v in self._true_inputs(np.asarray(times[:1])))
        return self._true_inputs(times)

    def _true_inputs(self, times):
        pi, vi, ai = self.table.axis_motion(self.inner_axis, times, physical=True)
        po, vo, ao = self.table.axis_motion(self.outer_axis, times, physical=True)
        return self.physics.inputs(*(np.asarray(x, dtype=float) for x in (pi, po, vi, vo, ai, ao)))

    def samples(self, times):
        """Raw internal samples (n, fields) at the given times: what the firmware reads from the sensors."""
        times = np.asarray(times, dtype=float)
        n = len(times)
        first_index = int(round((times[0] - self.start_time) * self.rate_hz)) if n else 0
        force, rate, angular_accel, motion_rate = self.true_inputs(times)
        temperature = self.model.temperature.at(times - self.start_time)
        out = np.zeros((n, self.field_count))
        dt = 1.0 / self.rate_hz
        for ch in self.channels:
            if ch.kind == "accel":
                x = force if ch.lever_arm is None else force + self.physics.lever_arm_force(
                    motion_rate, angular_accel, ch.lever_arm)
            else:
                x = rate
            y = x @ ch.k.T
            if ch.thermal:
                d_temp = (temperature - ch.reference_c)[:, None]
                y = y * (1.0 + ch.scale_tc * d_temp) + ch.bias_tc * d_temp
            y += ch.bias
            if ch.g_sensitivity is not None:
                y += force @ ch.g_sensitivity.T
            if ch.instability > 0:
                phi = np.exp(-dt / ch.tau)
                w = self.rng.standard_normal((n, len(ch.fields))) * ch.instability * np.sqrt(1 - phi * phi)
                drift, _ = lfilter([1.0], [1.0, -phi], w, zi=(phi * ch.gm_state)[None, :])
                ch.gm_state = drift[-1]
                y += drift
            if np.any(ch.flicker > 0):
                y += self._flicker(ch, first_index, n)
            if np.any(ch.random_walk > 0):
                steps = self.rng.standard_normal((n, len(ch.fields))) * ch.random_walk * np.sqrt(dt)
                walk = ch.rw_state + np.cumsum(steps, axis=0)
                ch.rw_state = walk[-1]
                y += walk
            if np.any(ch.noise):
                y += self.rng.standard_normal((n, len(ch.fields))) * ch.noise
            lsb, limit = ch.sensor.lsb, ch.sensor.range
            out[:, ch.fields] = np.round(np.clip(y, -limit, limit) / lsb) * lsb
        for index, offset in self.temperature_fields:
            out[:, index] = temperature + offset
        return out

    def _flicker(self, ch, first_index, n):
        """The flicker bias of n internal samples from first_index: the bank is stepped once per frame interval
        (its fastest process is far slower than the internal rate) and held over the interval's samples."""
        from rig_sim.flicker import FlickerBank
        hold = self.decimation
        if ch.flicker_bank is None:
            ch.flicker_bank = FlickerBank(ch.flicker, hold / self.rate_hz, self.rng, ch.flicker_band_s)
        blocks = (first_index + np.arange(n)) // hold
        last = int(blocks[-1])
        if last > ch.flicker_block:
            fresh = ch.flicker_bank.step(last - ch.flicker_block)
            values = fresh if ch.flicker_value is None else np.vstack([ch.flicker_value[-1:], fresh])
            base = ch.flicker_block + 1 if ch.flicker_value is None else ch.flicker_block
            ch.flicker_value, ch.flicker_base, ch.flicker_block = values, base, last
        return ch.flicker_value[np.clip(blocks - ch.flicker_base, 0, len(ch.flicker_value) - 1)]

    def frames(self, count):
        """The next `count` frames: (counters (count,), values (count, fields) float32)."""
        first = self.next_sample
        times = self.sample_time(first + np.arange(count * self.decimation))
        values = self.chain.process(self.samples(times)).astype(np.float32)
        counters = np.arange(self.next_counter, self.next_counter + count) - self._counter_base
        self.next_sample += count * self.decimation
        self.next_counter += count
        return counters, values

    def restart_counter(self):
        """The firmware restarts its frame counter (a reset of the unit): the next frame is counted 0 again."""
        self._counter_base = self.next_counter

    def encode(self, counters, values):
        """Frames on the wire, one bytes object per frame (the crc field's value is replaced by the CRC)."""
        body = np.empty((len(counters), 1 + self.field_count), dtype="<f4")
        body[:, 0] = counters
        body[:, 1:] = values
        rows = np.empty((len(counters), self.layout.frame_length), dtype=np.uint8)
        rows[:, :len(self.header)] = np.frombuffer(self.header, dtype=np.uint8)
        rows[:, len(self.header):] = body.view(np.uint8)
        if self.layout.crc_span is not None:
            seal_rows(self.layout, rows)
        return [row.tobytes() for row in rows]


class SensorUnitEmulator(PtyEmulator):
    """Streams a SensorUnit's frames in real time on a pseudo-terminal, with link faults and a truth file."""

    thread_name = "sensor-unit-emulator"

    def __init__(self, unit, link_path=None, faults=None, truth_file=None, chunk_s=0.02, seed=0,
                 truth_extra=None):
        super().__init__(link_path)
        self.unit = unit
        self.faults = faults or LinkFaults()
        self.truth_file = str(truth_file) if truth_file else None
        self.truth_extra = dict(truth_extra or {})
        self.frames_per_chunk = max(1, int(round(chunk_s * unit.rate_hz / unit.decimation)))
        self.rng = np.random.default_rng([int(seed), 11])
        self.counts = {name: 0 for name in FAULT_KINDS}
        self.counts.update(frames_lost_while_closed=0, overflowed_frames=0, late_frames=0)
        self.frames_generated = 0
        self.frames_sent = 0
        self.fault_log = []
        self._lock = threading.Lock()
        self._down_until = None
        self._reconnect_request = None
        self._truth_dirty = False
        self._truth_written = 0.0
        self._catching_up = False
        self.started_at = None

    # -- life cycle (start, stop, path: PtyEmulator's) ------------------------------------
    def _starting(self):
        self.started_at = time.monotonic()
        self.write_truth()

    def _stopped(self):
        self.write_truth()  # the final one

    def reconnect(self, down_s=None):
        """Closes the port now and brings it back after down_s (default faults.reconnect_down_s)."""
        self._reconnect_request = self.faults.reconnect_down_s if down_s is None else float(down_s)

    def set_link_faults(self, faults):
        self.faults = faults

    def fault_counts(self):
        with self._lock:
            return dict(self.counts)

    # -- streaming ------------------------------------------------------------------------
    def _serve(self):
        unit = self.unit
        while self._running.is_set():
            count = self.frames_per_chunk
            due = unit.frame_time(unit.next_counter + count - 1)
            while self._running.is_set():
                delay = due - time.monotonic()
                if delay <= 0:
                    break
                time.sleep(min(delay, 0.05))
            if not self._running.is_set():
                break
            # Behind (this process was not scheduled), the loop makes the chunks due without waiting: the same
            # chunks as ever (the same frames), sent late, or not at all while it catches up (see MAX_SEND_LAG_S).
            counters, values = unit.frames(count)
            lag = time.monotonic() - due                 # due: the chunk's last frame's time
            self._catching_up = lag > (CAUGHT_UP_S if self._catching_up else MAX_SEND_LAG_S)
            if self._catching_up:
                self._late(counters)
            else:
                self._emit(counters, unit.encode(counters, values))
            now = time.monotonic()
            if self._truth_dirty and now - self._truth_written > 0.5:
                self.write_truth()

    def _event(self, kind, counter):
        self.counts[kind] += 1
        self.fault_log.append({"counter": int(counter), "kind": kind})
        del self.fault_log[:-FAULT_LOG_LENGTH]
        self._truth_dirty = True

    def _late(self, counters):
        """Frames made but not sent (catching up): counted, and logged as runs {counter, kind, frames}."""
        with self._lock:
            self.frames_generated += len(counters)
            self.counts["late_frames"] += len(counters)
            last = self.fault_log[-1] if self.fault_log else None
            if last and last["kind"] == "late_frames" and last["counter"] + last["frames"] == counters[0]:
                last["frames"] += len(counters)
            else:
                self.fault_log.append({"counter": int(counters[0]), "kind": "late_frames", "frames": len(counters)})
                del self.fault_log[:-FAULT_LOG_LENGTH]
            self._truth_dirty = True

    def _emit(self, counters, frames):
        f = self.faults
        draws = self.rng.random((len(frames), len(FAULT_KINDS)))
        out = []
        with self._lock:
            self.frames_generated += len(frames)
            for counter, frame, draw in zip(counters, frames, draws):
                now = time.monotonic()
                if self._reconnect_request is not None or draw[5] < f.reconnects:
                    down = self._reconnect_request if self._reconnect_request is not None else f.reconnect_down_s
                    self._reconnect_request = None
                    self._flush(out)
                    out = []
                    if self._master is not None:
                        self._close_pty()
                        self._event("reconnects", counter)
                    self._down_until = now + down
                if self._down_until is not None:
                    if now < self._down_until:
                        self.counts["frames_lost_while_closed"] += 1
                        self._truth_dirty = True
                        continue
                    self._open_pty()
                    self._down_until = None
                if draw[1] < f.dropped_frames:
                    self._event("dropped_frames", counter)
                    continue
                if draw[3] < f.garbage_inserts:
                    size = int(self.rng.integers(1, 33))
                    out.append(self.rng.integers(0, 256, size, dtype=np.uint8).tobytes())
                    self._event("garbage_inserts", counter)
                if draw[4] < f.ff_runs:
                    out.append(b"\xff" * int(self.rng.integers(1, 25)))
                    self._event("ff_runs", counter)
                if draw[2] < f.truncated_frames:
                    out.append(frame[:int(self.rng.integers(1, len(frame)))])
                    self._event("truncated_frames", counter)
                    continue
                if draw[0] < f.flipped_bytes:
                    data = bytearray(frame)
                    data[int(self.rng.integers(0, len(data)))] ^= int(self.rng.integers(1, 256))
                    frame = bytes(data)
                    self._event("flipped_bytes", counter)
                out.append(frame)
                self.frames_sent += 1
            self._flush(out)

    def _flush(self, pieces):
        if not pieces or self._master is None:
            return
        data = b"".join(pieces)
        try:
            written = os.write(self._master, data)
        except BlockingIOError:
            written = 0
        except OSError:
            return
        if written < len(data):  # nobody reads and the pty buffer is full: the rest is lost
            lost = max(1, (len(data) - written) // self.unit.layout.frame_length)
            self.counts["overflowed_frames"] += lost
            self.frames_sent -= min(lost, self.frames_sent)

    # -- truth ----------------------------------------------------------------------------
    def truth(self):
        """The ground truth as YAML data (see docs/contracts.md, "Ground truth of the simulated rig")."""
        unit, model = self.unit, self.unit.model
        with self._lock:
            faults = dict(self.counts)
            log = list(self.fault_log)
            generated, sent = self.frames_generated, self.frames_sent
        elapsed = time.monotonic() - self.started_at if self.started_at else 0.0
        data = {
            "format": TRUTH_FORMAT,
            "updated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds"),
            "layout": unit.layout.path,
            "error_model": model.path,
            "seed": model.seed,
            "frame_id": unit.layout.frame_id.decode(),
            "firmware": {"internal_rate_hz": unit.rate_hz, "decimation": unit.decimation,
                         "filter_cutoff_hz": model.firmware.filter_cutoff_hz,
                         "frame_rate_hz": unit.rate_hz / unit.decimation},
            "temperature": asdict(model.temperature),
            "physics": {"latitude_deg": unit.latitude_deg, "heading_deg": unit.heading_deg,
                        "mount": unit.mount.tolist(), "inner_axis": unit.inner_axis,
                        "outer_axis": unit.outer_axis},
            "link_faults": asdict(self.faults),
            "triads": model.truth_triads(),
            "noise": model.truth_noise(),
            "parameters": model.truth_parameters(),
            "faults": faults,
            "fault_log": log,
            "first_counter": 0,
            "frames_generated": generated,
            "frames_sent": sent,
            "elapsed_s": round(elapsed, 3),
        }
        data.update(self.truth_extra)
        return data

    def write_truth(self):
        """Rewrites the truth file atomically (a reader never sees half a file)."""
        self._truth_dirty = False
        self._truth_written = time.monotonic()
        if not self.truth_file:
            return
        path = pathlib.Path(self.truth_file)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        tmp.write_text(yaml.safe_dump(self.truth(), sort_keys=False, width=120, default_flow_style=None), encoding="utf-8")
        os.replace(tmp, path)
