"""Averaging windows of raw frames, chosen by sample counter, so a run and its offline replay average the same frames."""

import numpy as np
import yaml
from calib_solver import observations as obs_module

# Window kinds: STATIC gives accel observations (and gyro ones, at rest, in a gyro_at_rest procedure), ROTATE
# gyro observations, REMOVE_OFFSET gyro offsets.
KIND_OF_COMMAND = {"STATIC": "accel", "ROTATE": "gyro", "REMOVE_OFFSET": "offset"}
TRIAD_KIND = {"accel": "accel", "gyro": "gyro", "offset": "gyro"}

# A damaged frame: a value of the window no honest frame could hold (a byte flipped inside a finite float32
# on a link without checksum). It lies beyond REJECT_SIGMAS robust sigmas (1.4826 x the median absolute
# deviation) from the window's median AND beyond the floor of its field's kind (docs/estimation.md, "Damaged
# frames"): Gaussian noise reaches 10 sigma once in 1e23 frames, and the floor keeps a quiet field (a constant
# temperature, MAD 0) from rejecting an honest change of a few LSB.
REJECT_SIGMAS = 10.0
REJECT_FLOOR = {"accel": 0.005, "gyro": 0.05, "temp": 1.0}   # g, deg/s, degC (the layout's units)
REJECT_MIN_FRAMES = 8        # fewer frames give no median to judge by: all are kept


class FieldOrder:
    """Puts a raw frame's values (named by its field_names, the logged fields only) into layout order.

    Fields the frame does not carry (log: false) read NaN, so a triad built on one cannot be averaged quietly.
    """

    def __init__(self, layout):
        self.layout = layout
        self._maps = {}

    def __call__(self, field_names, values):
        key = tuple(field_names)
        index = self._maps.get(key)
        if index is None:
            position = {name: k for k, name in enumerate(key)}
            index = self._maps[key] = np.array([position.get(f.name, -1) for f in self.layout.fields])
        values = np.asarray(values, dtype=float)
        if len(key) != len(values):
            raise ValueError(f"raw frame: {len(values)} values for {len(key)} field names")
        padded = np.append(values, np.nan)
        return padded[index]


def triads_of(layout, kind):
    """The layout's triads a window of this kind averages."""
    return [t for t in layout.triads.values() if t.kind == TRIAD_KIND[kind]]


def temperature_indices(layout, triad):
    """Field indices of the temperatures of the sensors a triad is made of (its temperature is their mean)."""
    by_name = {f.name: f for f in layout.fields}
    sensors = {by_name[name].sensor for name in triad.fields}
    return [f.index for f in layout.fields if f.kind == "temp" and f.sensor in sensors]


class Window:
    """Collects the frames of one window: it opens at the first frame sampled at or after a time, holds `count`.

    Opening by sample time, not by arrival, keeps a window clean of motion however late frames come in.
    """

    def __init__(self, kind, count):
        self.kind = kind
        self.count = max(1, int(count))
        self.open_at = None          # ns, sample time from which the window may open
        self.first_counter = None
        self.last_counter = None
        self.epoch = None            # counter restarts of the run before the window's first frame
        self.frames = []             # (counter, values) in arrival order
        self.stamps = []             # their sample times (ns)
        self.complete = False
        self._sum = None

    @property
    def armed(self):
        return self.open_at is not None

    def arm(self, open_at_ns):
        """The condition holds (settled, steady): the window opens with the first frame sampled from open_at_ns."""
        self.open_at = int(open_at_ns)

    def add(self, counter, values, stamp_ns):
        """Offers a frame with its sample time (ns); True once the window holds its last frame."""
        if not self.armed or self.complete:
            return self.complete
        if self.first_counter is None:
            if stamp_ns < self.open_at:
                return False
            self.first_counter = counter
            self.last_counter = counter + self.count - 1
        if counter < self.first_counter:
            return False
        if counter <= self.last_counter:
            values = np.asarray(values, dtype=float)
            self.frames.append((counter, values))
            self.stamps.append(stamp_ns)
            self._sum = values.copy() if self._sum is None else self._sum + values
        if counter >= self.last_counter:
            self.complete = True
        return self.complete

    def mean_values(self):
        """The running mean of every field so far (None before the first frame)."""
        return None if self._sum is None else self._sum / len(self.frames)


def window_spec(step, kind, window, rate_hz, triads, references=None, offsets=None, pose=None, speed=None,
                force=None):
    """What the END step event records: enough to re-extract and re-average the same frames offline."""
    spec = {"step": int(step), "kind": kind, "first_counter": int(window.first_counter),
            "last_counter": int(window.last_counter), "frames": len(window.frames), "rate_hz": float(rate_hz),
            "triads": {}}
    for triad in triads:
        entry = {"fields": list(triad.fields)}
        if references is not None:
            entry["reference"] = [float(v) for v in references[triad.name]]
        offset = (offsets or {}).get(triad.name)
        if offset is not None:
            entry["offset_removed"] = [float(v) for v in offset]
        spec["triads"][triad.name] = entry
    if pose is not None:
        spec["pose"] = [float(v) for v in pose]
    if speed is not None:
        spec["speed"] = [float(v) for v in speed]
    if force is not None:
        spec["force"] = [float(v) for v in force]
    return spec


def dump_spec(spec):
    return yaml.safe_dump(spec, sort_keys=False)


def damaged(columns, floors):
    """Which rows (frames) of an N x k window hold a value beyond REJECT_SIGMAS robust sigmas and the floor."""
    columns = np.asarray(columns, dtype=float)
    if columns.shape[0] < REJECT_MIN_FRAMES:
        return np.zeros(columns.shape[0], dtype=bool)
    deviation = np.abs(columns - np.median(columns, axis=0))
    limit = np.maximum(REJECT_SIGMAS * 1.4826 * np.median(deviation, axis=0), np.asarray(floors, dtype=float))
    return np.any(deviation > limit, axis=1)


def evaluate(spec, frames, layout, rejected=None):
    """Averages the frames (counter, values) of a window spec: accel/gyro -> Observations, offset -> offsets.

    Frames outside [first_counter, last_counter] are ignored; the rest are taken in counter order, so the
    online run and an offline replay of the bag give the same numbers from the same frames. A damaged frame
    (see `damaged`: in the triad's fields or its temperatures) is left out of that triad's average; a dict
    given as `rejected` gets {triad: frames left out} for each triad that lost any.
    """
    first, last = spec["first_counter"], spec["last_counter"]
    chosen = sorted(((c, v) for c, v in frames if first <= c <= last), key=lambda cv: cv[0])
    if not chosen:
        raise obs_module.ObservationError(f"step {spec['step']}: no frames in the window {first}..{last}")
    data = np.array([v for _, v in chosen], dtype=float)
    kind = spec["kind"]
    results = {} if kind == "offset" else []
    for name, entry in spec["triads"].items():
        triad = layout.triads[name]
        samples = data[:, list(triad.indices)]
        missing = [f for f, column in zip(triad.fields, samples.T) if np.all(np.isnan(column))]
        if missing:
            raise obs_module.ObservationError(f"step {spec['step']}: triad {name}: field {missing[0]} is not in the "
                                              f"raw frames (log: false in the layout?)")
        temps = [k for k in temperature_indices(layout, triad) if np.all(np.isfinite(data[:, k]))]
        floors = [REJECT_FLOOR[triad.kind]] * 3 + [REJECT_FLOOR["temp"]] * len(temps)
        bad = damaged(np.hstack([samples, data[:, temps]]), floors)
        keep = ~bad
        if bad.any():
            samples = samples[keep]
            if rejected is not None:
                rejected[name] = int(bad.sum())
        offset = entry.get("offset_removed")
        if offset is not None:
            samples = samples - np.asarray(offset)
        if kind == "offset":
            reference = np.asarray(entry.get("reference", [0.0, 0.0, 0.0]))
            results[name] = samples.mean(axis=0) - reference
            continue
        temperature = float(data[keep][:, temps].mean()) if temps else None
        # Each triad observes as its kind: a STATIC window of a gyro_at_rest procedure holds gyro triads too.
        results.append(obs_module.observation_from_window(
            spec["step"], triad.kind, name, entry["reference"], samples, spec["rate_hz"], temperature=temperature,
            pose=tuple(spec["pose"]) if "pose" in spec else None,
            speed=tuple(spec["speed"]) if "speed" in spec else None,
            force=spec.get("force") if triad.kind == "gyro" else None))
    return results
