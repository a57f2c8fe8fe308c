"""The noise of every axis of a recording: overlapping Allan deviation and IEEE Std 952 terms, as one result object.

`analyse(path, topics)` streams the recording (imu_noise.source) into one AllanAccumulator per stream and
fits every axis (imu_noise.fit). `NoiseResult.as_dict()` is the plain data of noise.yaml, also the hook for a
calibration store. Units: SI (m/s^2, rad/s) for the fit; noise.yaml adds the datasheet units.
"""

from __future__ import annotations

import dataclasses
import datetime

import numpy as np

from imu_noise.allan import AllanAccumulator
from imu_noise.fit import FLICKER, fit_channel
from imu_noise.rest import RestTracker
from imu_noise.source import Blocks

FORMAT = "autocal-noise/1"
G = 9.80665
# Datasheet units per SI unit: (white noise, bias instability, random walk) of each kind.
DATASHEET = {
    "accel": {"white_noise": ("ug/sqrt(Hz)", 1e6 / G), "bias_instability": ("ug", 1e6 / G),
              "random_walk": ("ug/sqrt(s)", 1e6 / G)},
    "gyro": {"white_noise": ("deg/sqrt(h)", 180 / np.pi * 60.0), "bias_instability": ("deg/h", 180 / np.pi * 3600.0),
             "random_walk": ("deg/h/sqrt(h)", 180 / np.pi * 3600.0 * 60.0)},
}
SI = {"accel": ("m/s^2/sqrt(Hz)", "m/s^2", "m/s^2/sqrt(s)"), "gyro": ("rad/s/sqrt(Hz)", "rad/s", "rad/s/sqrt(s)")}
NAMES = {"accel": ("velocity random walk", "bias instability", "acceleration random walk"),
         "gyro": ("angle random walk", "bias instability", "rate random walk")}


@dataclasses.dataclass
class StreamNoise:
    stream: object               # imu_noise.source.Stream
    deviation: object            # imu_noise.allan.AllanDeviation (SI)
    fits: dict                   # axis -> NoiseFit (or the error text when it could not be fitted)
    rest_s: tuple = None         # (start, end) s of the rest analysed when the recording moved, else None


@dataclasses.dataclass
class NoiseResult:
    bag: str
    streams: list                # StreamNoise
    salvage: object

    def as_dict(self):
        """noise.yaml as plain data (for a calibration store too)."""
        out = {"format": FORMAT, "bag": self.bag,
               "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
               "salvage": self.salvage.describe() if self.salvage is not None else None,
               "method": {"deviation": "overlapping Allan deviation (docs/noise.md)",
                          "fit": "IEEE Std 952: AVAR = N^2/tau + (0.664 B)^2 + K^2 tau/3, weighted NNLS on octave taus; "
                                 "N read at tau = 1 s, K at tau = 3 s, B = floor / 0.664; sigmas 1-sigma"},
               "streams": {}}
        for sn in self.streams:
            s, dev = sn.stream, sn.deviation
            entry = {"kind": s.kind, "frame_id": s.frame_id, "messages": s.messages,
                     "duration_s": float(dev.samples / dev.rate_hz), "rate_hz": float(dev.rate_hz),
                     "lost_frames": s.lost_frames, "groups": {}}
            if sn.rest_s is not None:
                entry["rest_s"] = [round(float(t), 3) for t in sn.rest_s]
            for group, axes in s.groups.items():
                entry["groups"][group] = {a: _axis(sn, name) for a, name in axes.items()}
            out["streams"][s.topic] = entry
        return out


def _axis(sn, name):
    fit = sn.fits[name]
    kind = sn.stream.kinds[sn.stream.axes.index(name)]
    base = {"field": name, "kind": kind}
    if isinstance(fit, str):
        base["error"] = fit
        return base
    si = dict(zip(("white_noise", "bias_instability", "random_walk"), SI[kind]))
    for key, label in zip(("white_noise", "bias_instability", "random_walk"), NAMES[kind]):
        term = getattr(fit, key)
        unit, factor = DATASHEET[kind][key]
        base[key] = {"name": label, "si": {"unit": si[key], **term.as_dict()},
                     "datasheet": {"unit": unit, "value": float(term.value * factor), "sigma": float(term.sigma * factor)}}
    base["bias_instability"]["adev_floor_si"] = float(FLICKER * fit.bias_instability.value)
    base["fit_tau_s"] = list(fit.fit_tau_s)
    return base


def analyse(path, topics=None, progress=None):
    """The NoiseResult of a run directory, bag directory or .mcap (see imu_noise.source.blocks for topics).

    A stream that moves is analysed over its longest rest only (imu_noise.rest): a second pass reads it."""
    accumulators, trackers, streams, reader = _accumulate(path, topics, progress)
    spans = {}
    for topic, tracker in trackers.items():
        span = tracker.rest_span()
        if span is not None:
            spans[topic] = span
    if spans:
        again, _, _, _ = _accumulate(path, list(spans), progress, spans)
        accumulators.update(again)
    results = []
    for topic, stream in streams.items():
        acc = accumulators[topic]
        rate = stream.rate_hz or 1.0
        dev = acc.result(stream.axes)
        # The accumulator ran at rate 1 (the variance's tau0 cancels): the taus in seconds now.
        dev.rate_hz, dev.tau = rate, dev.m / rate
        fits = {}
        for c, name in enumerate(stream.axes):
            try:
                fits[name] = fit_channel(dev, c)
            except ValueError as exc:
                fits[name] = str(exc)
        span = spans.get(topic)
        rest = None if span is None else (span[0] / rate, span[1] / rate)
        results.append(StreamNoise(stream, dev, fits, rest))
    return NoiseResult(str(reader.bag), results, reader.salvage)


def _accumulate(path, topics, progress, spans=None):
    """One pass: an AllanAccumulator and a RestTracker per stream (only the samples of spans[topic] when given)."""
    accumulators, trackers, seen = {}, {}, {}
    source = Blocks(path, topics)
    for stream, values, _ in source:
        acc = accumulators.get(stream.topic)
        if acc is None:
            acc = accumulators[stream.topic] = AllanAccumulator(1.0, len(stream.axes))
            trackers[stream.topic] = RestTracker(len(stream.axes))
        first = seen.get(stream.topic, 0)
        seen[stream.topic] = first + len(values)
        if spans is not None:
            a, b = spans[stream.topic]
            values = values[max(a - first, 0):max(b - first, 0)]
            if not len(values):
                continue
        else:
            trackers[stream.topic].add(values)
        acc.add(values)
        if progress:
            progress(stream.topic, acc.samples)
    return accumulators, trackers, source.streams, source.reader


def noise_result(path, topics=None):
    """The hook for a calibration store: the noise of a recording as plain data (noise.yaml's)."""
    return analyse(path, topics).as_dict()
