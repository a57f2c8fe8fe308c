"""Reading a noise.yaml back (autocal-noise/1): each raw field's noise per sample, for the bridge's covariances."""

from __future__ import annotations

import math
import pathlib

from autocal_core.yamlfile import InputError, load_yaml

FORMAT = "autocal-noise/1"
G = 9.80665
RAD = math.pi / 180.0


class NoiseFileError(ValueError):
    """A noise file that cannot serve: names the file, the entry and the reason."""


def field_noise_rms(path):
    """{field name: white noise RMS of one sample in the field's unit (g, deg/s)} of an autocal run's raw frames.

    One sample at rate f of white noise with density N has variance N^2 f (N in SI from the fit)."""
    path = pathlib.Path(path)
    try:
        data = load_yaml(path, "noise file")
    except InputError as exc:
        raise NoiseFileError(str(exc)) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise NoiseFileError(f"{path}: format: {data.get('format') if isinstance(data, dict) else data!r} is not "
                             f"allowed; allowed: {FORMAT} (a noise.yaml of autocal noise)")
    out = {}
    for topic, stream in (data.get("streams") or {}).items():
        if not isinstance(stream, dict) or stream.get("kind") != "raw_frame":
            continue
        rate = stream.get("rate_hz")
        if not isinstance(rate, (int, float)) or not rate > 0:
            raise NoiseFileError(f"{path}: streams.{topic}.rate_hz: {rate!r} must be a number > 0")
        for group, axes in (stream.get("groups") or {}).items():
            for axis, entry in (axes or {}).items():
                where = f"streams.{topic}.groups.{group}.{axis}"
                if not isinstance(entry, dict) or "white_noise" not in entry:
                    continue
                try:
                    density = float(entry["white_noise"]["si"]["value"])
                    kind = entry["kind"]
                except (KeyError, TypeError, ValueError):
                    raise NoiseFileError(f"{path}: {where}.white_noise.si.value: missing or not a number") from None
                if kind not in ("accel", "gyro") or not math.isfinite(density) or density < 0:
                    raise NoiseFileError(f"{path}: {where}: kind {kind!r} / white noise {density!r} "
                                         f"(allowed: accel or gyro, a finite number >= 0)")
                out[entry.get("field", "")] = density * math.sqrt(rate) / (G if kind == "accel" else RAD)
    if not out:
        raise NoiseFileError(f"{path}: no raw-frame fields (streams of kind raw_frame): the bridge's covariances "
                             f"need the noise of an autocal run's raw frames")
    return out
