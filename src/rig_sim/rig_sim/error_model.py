"""The error model of a simulated sensor unit: a YAML file per unit, validated against its layout, drawn with a seed.

Each sensor (an accelerometer triad or a gyro, one or more channels) turns its true input x
(specific force in g or rate in deg/s, in unit axes) into raw readings

    raw = (1 + scale_tc dT) * (D (I + Mis) R^T) x + b + bias_tc dT + drift(t) + G f + noise

with D = diag(1 + scale), Mis the full 3x3 misalignment (zero diagonal), R the module's mounting
(module axes -> unit axes: 90-degree turns and sign flips), G the gyro's g-sensitivity, dT the
temperature above the reference, then saturated at the range and quantised to the LSB.
The exact correction of a layout triad (true = M [raw; 1]) comes from its channels' rows:
raw = K x + b gives M = [K^-1, -K^-1 b] (at the start temperature; drift, g-sensitivity,
noise, saturation and quantisation are not part of it).
"""

import pathlib
from dataclasses import dataclass, field

import numpy as np
from autocal_core.yamlfile import InputError, brief, finite_number, key_text, load_yaml, mapping_problem, one_line

FORMAT = "autocal-error-model/1"
KINDS = ("accel", "gyro")
UNITS = {"accel": "g", "gyro": "deg/s"}
AXES = ("x", "y", "z")
_UNIT_AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0), "-z": (2, -1.0)}

HERE = pathlib.Path(__file__).resolve().parent


def _share(package, *parts):
    """A file of a package's share/ (installed), else of its source tree (a checkout without colcon)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = pathlib.Path(get_package_share_directory(package), *parts)
        if path.exists():
            return path
    except Exception:  # noqa: BLE001 - not installed or no ament index: fall back to the source tree
        pass
    for root in (HERE.parent, HERE.parents[1] / package, HERE.parents[2] / "src" / package):
        path = pathlib.Path(root, *parts)
        if path.exists():
            return path
    return pathlib.Path(package, *parts)


def default_error_model_file(layout_file):
    """error_model_<layout file stem>.yaml of rig_sim's config (scc4, six_dof are shipped).

    A checksummed variant <stem>_crc carries the same sensors: it takes error_model_<stem>.yaml.
    """
    stem = pathlib.Path(layout_file).stem
    path = _share("rig_sim", "config", f"error_model_{stem}.yaml")
    if not path.exists() and stem.endswith("_crc"):
        path = _share("rig_sim", "config", f"error_model_{stem[:-len('_crc')]}.yaml")
    if not path.exists():
        shipped = sorted(p.name for p in path.parent.glob("error_model_*.yaml"))
        raise ErrorModelError(path, "error_model_file", f"no error model for layout {layout_file}; "
                                                        f"give error_model_file (shipped: {', '.join(shipped)})")
    return path



_TOP = {"format", "layout", "firmware", "temperature", "models", "draw", "sensors", "run_drift"}
# run_drift.<kind>: what each run adds to every sensor of the kind (the unit ages between calibrations).
_RUN_DRIFT = {"bias", "scale"}
_FIRMWARE = {"internal_rate_hz", "decimation", "filter_cutoff_hz"}
_TEMPERATURE = {"start_c", "reference_c", "drift_c_per_h", "amplitude_c", "period_s"}
_MODEL = {"range", "counts_per_unit", "noise_rms"}
_DRAW = {"bias", "scale", "misalignment", "bias_tc", "scale_tc"}
_SENSOR = {"kind", "model", "channels", "temperature", "temperature_offset_c", "mounting",
           "lever_arm_m", "bias", "scale", "misalignment", "noise_rms", "bias_tc", "scale_tc",
           "bias_instability", "bias_random_walk", "bias_flicker", "bias_flicker_band_s", "g_sensitivity"}


class ErrorModelError(ValueError):
    """An invalid error model file: names the file, the entry and the reason."""

    def __init__(self, path, entry, reason):
        self.path, self.entry, self.reason = str(path), entry, reason
        super().__init__(one_line(f"{self.path}: {entry}: {reason}"))


@dataclass(frozen=True)
class Firmware:
    """The interface firmware's chain: sampling, Butterworth cutoff, decimation by averaging."""

    internal_rate_hz: float = 500.0
    decimation: int = 10
    filter_cutoff_hz: float = 5.0

    @property
    def frame_rate_hz(self):
        return self.internal_rate_hz / self.decimation


@dataclass(frozen=True)
class TemperatureProfile:
    """The unit's temperature against time since start: start + drift + a sine (degC)."""

    start_c: float = 25.0
    reference_c: float = 25.0
    drift_c_per_h: float = 0.0
    amplitude_c: float = 0.0
    period_s: float = 600.0

    def at(self, t):
        t = np.asarray(t, dtype=float)
        return (self.start_c + self.drift_c_per_h * t / 3600.0
                + self.amplitude_c * np.sin(2 * np.pi * t / self.period_s))


@dataclass
class SensorModel:
    """One sensing element (accelerometer triad or gyro) with every parameter drawn."""

    name: str
    kind: str
    model: str
    channels: tuple            # (module axis index, layout field index) per output channel
    temperature_field: object  # layout field index of its temperature reading, or None
    temperature_offset_c: float
    mounting: np.ndarray       # R: module axes -> unit axes
    lever_arm_m: np.ndarray    # position in unit axes, m (centripetal acceleration)
    bias: np.ndarray           # per module axis, in the unit (g, deg/s)
    scale: np.ndarray          # relative scale-factor error per module axis
    misalignment: np.ndarray   # 3x3, zero diagonal, rad
    noise_rms: np.ndarray      # white noise per internal sample
    bias_tc: np.ndarray        # bias change per degC
    scale_tc: np.ndarray       # relative scale change per degC
    instability_sigma: float   # first-order Gauss-Markov bias: steady sigma ...
    instability_tau_s: float   # ... and correlation time
    random_walk: np.ndarray    # bias (rate / acceleration) random walk per module axis, unit per sqrt(s)
    g_sensitivity: np.ndarray  # 3x3, gyro only: deg/s per g of specific force
    range: float
    lsb: float
    flicker: np.ndarray = field(default_factory=lambda: np.zeros(3))  # IEEE 952 bias instability B per axis
    flicker_band_s: tuple = (0.005, 1.0e5)                            # correlation times of its bank (rig_sim.flicker)

    def white_density(self, rate_hz):
        """White noise density per module axis (unit/sqrt(Hz)): per-sample noise and quantisation at the rate."""
        return np.sqrt(self.noise_rms ** 2 + self.lsb ** 2 / 12.0) / np.sqrt(rate_hz)

    def sensitivity(self):
        """K (3x3, module axes in rows): raw = K x + b for x in unit axes."""
        return np.diag(1.0 + self.scale) @ (np.eye(3) + self.misalignment) @ self.mounting.T

    @property
    def axes(self):
        return np.array([axis for axis, _ in self.channels])

    @property
    def fields(self):
        return np.array([index for _, index in self.channels])

    def parameters(self):
        """The drawn parameters as plain YAML data (for the truth file)."""
        def lst(a):
            return np.asarray(a, dtype=float).round(12).tolist()
        return {
            "kind": self.kind, "model": self.model, "units": UNITS[self.kind],
            "channels": {AXES[a]: None for a, _ in self.channels},  # filled by the caller with names
            "mounting": lst(self.mounting), "lever_arm_m": lst(self.lever_arm_m),
            "bias": lst(self.bias), "scale": lst(self.scale), "misalignment": lst(self.misalignment),
            "noise_rms": lst(self.noise_rms), "bias_tc": lst(self.bias_tc), "scale_tc": lst(self.scale_tc),
            "bias_instability": {"sigma": float(self.instability_sigma), "tau_s": float(self.instability_tau_s)},
            "bias_random_walk": lst(self.random_walk), "g_sensitivity": lst(self.g_sensitivity),
            "bias_flicker": lst(self.flicker), "bias_flicker_band_s": [float(v) for v in self.flicker_band_s],
            "range": float(self.range), "lsb": float(self.lsb),
            "sensitivity": lst(self.sensitivity()),
        }


@dataclass
class ErrorModel:
    """A validated, drawn error model bound to one layout."""

    path: str
    layout: object
    firmware: Firmware
    temperature: TemperatureProfile
    sensors: dict = field(default_factory=dict)
    seed: int = 0
    ages: bool = False      # run_drift moves some sensor: the unit's earlier runs (run_index) change it

    def channel_of_field(self):
        """Layout field index -> (sensor, module axis) for every modelled accel/gyro field."""
        return {index: (sensor, axis) for sensor in self.sensors.values() for axis, index in sensor.channels}

    def linear_rows(self, field_index, temperature_c=None):
        """(k, b): the field's raw = k . x + b at a temperature (default: the start temperature)."""
        sensor, axis = self.channel_of_field()[field_index]
        dt = (self.temperature.start_c if temperature_c is None else temperature_c) - self.temperature.reference_c
        k = sensor.sensitivity()[axis] * (1.0 + sensor.scale_tc[axis] * dt)
        return k, sensor.bias[axis] + sensor.bias_tc[axis] * dt

    def correction(self, triad_name, temperature_c=None):
        """The exact 3x4 correction M of a layout triad: true = M [raw; 1]."""
        triad = self.layout.triads[triad_name]
        rows = [self.linear_rows(i, temperature_c) for i in triad.indices]
        k = np.array([r[0] for r in rows])
        b = np.array([r[1] for r in rows])
        k_inv = np.linalg.inv(k)
        return np.hstack([k_inv, (-k_inv @ b)[:, None]])

    def expected_raw(self, field_index, x, temperature_c=None):
        """The noise-free, unquantised raw reading of a field for true input x (unit axes)."""
        k, b = self.linear_rows(field_index, temperature_c)
        return float(np.dot(k, x) + b)

    def truth_triads(self):
        out = {}
        for name, triad in self.layout.triads.items():
            out[name] = {"kind": triad.kind, "units": UNITS[triad.kind],
                         "matrix": self.correction(name).round(12).tolist()}
        return out

    def truth_noise(self):
        """The IEEE 952 terms of every modelled field, as fitted from an Allan deviation (layout units).

        white_noise: N (unit/sqrt(Hz)), bias_instability: B (unit, the flicker bank's; the Gauss-Markov
        bias is not part of it), random_walk: K (unit/sqrt(s)). The firmware's filter and decimation keep
        the low-frequency density (unity gain at DC), so N is the internal samples' density.
        """
        names = self.layout.field_names
        out = {}
        for sensor in self.sensors.values():
            density = sensor.white_density(self.firmware.internal_rate_hz)
            for axis, index in sensor.channels:
                out[names[index]] = {"white_noise": float(density[axis]),
                                     "bias_instability": float(sensor.flicker[axis]),
                                     "random_walk": float(sensor.random_walk[axis]),
                                     "gauss_markov": {"sigma": float(sensor.instability_sigma),
                                                      "tau_s": float(sensor.instability_tau_s)},
                                     "unit": UNITS[sensor.kind]}
        return out

    def truth_parameters(self):
        names = self.layout.field_names
        out = {}
        for name, sensor in self.sensors.items():
            params = sensor.parameters()
            params["channels"] = {AXES[a]: names[i] for a, i in sensor.channels}
            params["temperature"] = names[sensor.temperature_field] if sensor.temperature_field is not None else None
            out[name] = params
        return out


def load_error_model(path, layout, seed=0, run_index=0):
    """Reads, validates and draws an error model file for a layout; raises ErrorModelError.

    run_index: the unit's runs before this one; with the model's `run_drift` each adds its bias and
    scale steps (the same seed keeps the unit, run_index ages it)."""
    path = pathlib.Path(path)
    try:
        data = load_yaml(path, "error model file")
    except InputError as exc:
        raise ErrorModelError(path, "(file)", exc.reason) from None
    return build_error_model(data, layout, seed, path, run_index)


def build_error_model(data, layout, seed=0, path="<data>", run_index=0):
    """Validates error model data (as loaded from YAML) against a layout and draws its parameters."""
    return _Builder(path, layout, seed, run_index).build(data)


class _Builder:
    def __init__(self, path, layout, seed, run_index=0):
        self.path, self.layout, self.seed, self.run_index = path, layout, int(seed), int(run_index)
        self.rng = np.random.default_rng(self.seed)

    def fail(self, entry, reason):
        raise ErrorModelError(self.path, entry, reason)

    def mapping(self, value, entry, allowed, required=()):
        problem = mapping_problem(value, allowed, required)
        if problem:
            self.fail(entry, problem)
        return value

    def number(self, value, entry, low=-np.inf, high=np.inf, low_open=False):
        if finite_number(value) is None:
            self.fail(entry, f"{brief(value)} must be a finite number")
        if value < low or value > high or (low_open and value == low):
            self.fail(entry, f"{brief(value)} out of range {'(' if low_open else '['}{low}, {high}]")
        return float(value)

    def vector(self, value, entry, n=3, low=-np.inf, high=np.inf):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return np.full(n, self.number(value, entry, low, high))
        if not isinstance(value, list) or len(value) != n:
            self.fail(entry, f"must be a number or a list of {n} numbers")
        return np.array([self.number(v, f"{entry}[{i}]", low, high) for i, v in enumerate(value)])

    def matrix(self, value, entry):
        if not isinstance(value, list) or len(value) != 3 or not all(isinstance(r, list) and len(r) == 3 for r in value):
            self.fail(entry, "must be a 3x3 list of lists")
        return np.array([[self.number(v, f"{entry}[{i}][{j}]", -1e3, 1e3) for j, v in enumerate(row)]
                         for i, row in enumerate(value)])

    def build(self, data):
        self.mapping(data, "(top level)", _TOP, ("format", "models", "sensors"))
        if data["format"] != FORMAT:
            self.fail("format", f"{brief(data['format'])} is not allowed; allowed: {FORMAT}")
        if "layout" in data:
            # One frame_id, or a list: a model serves the layouts whose frames carry the same sensors
            # (scc4 and scc4_crc, which only adds the checksum).
            served = data["layout"] if isinstance(data["layout"], list) else [data["layout"]]
            if self.layout.frame_id.decode() not in served:
                self.fail("layout", f"{brief(data['layout'])} does not name the layout's frame_id "
                                    f"{self.layout.frame_id.decode()!r} ({self.layout.path})")
        fw = self.mapping(data.get("firmware", {}), "firmware", _FIRMWARE)
        firmware = Firmware(
            internal_rate_hz=self.number(fw.get("internal_rate_hz", 500.0), "firmware.internal_rate_hz", 10, 20000),
            decimation=int(self.number(fw.get("decimation", 10), "firmware.decimation", 1, 1000)),
            filter_cutoff_hz=self.number(fw.get("filter_cutoff_hz", 5.0), "firmware.filter_cutoff_hz", 0, 1e4, True))
        if firmware.filter_cutoff_hz >= firmware.internal_rate_hz / 2:
            self.fail("firmware.filter_cutoff_hz", f"{firmware.filter_cutoff_hz} must be below half the "
                                                   f"internal rate ({firmware.internal_rate_hz / 2} Hz)")
        tp = self.mapping(data.get("temperature", {}), "temperature", _TEMPERATURE)
        limits = {"start_c": (-80, 200), "reference_c": (-80, 200), "drift_c_per_h": (-1e6, 1e6),
                  "amplitude_c": (0, 200), "period_s": (0, 1e9)}
        temperature = TemperatureProfile(**{k: self.number(v, f"temperature.{k}", *limits[k], k == "period_s")
                                            for k, v in tp.items()})
        models = self.models(data["models"])
        draw = self.draws(data.get("draw", {}))
        sensors = data["sensors"]
        if not isinstance(sensors, dict) or not sensors:
            self.fail("sensors", "must be a non-empty mapping of name -> sensor")
        built = {name: self.sensor(name, item, models, draw) for name, item in sensors.items()}
        drift = self.mapping(data.get("run_drift", {}), "run_drift", KINDS)
        ages = False
        for kind in KINDS:
            step = self.mapping(drift.get(kind, {}), f"run_drift.{kind}", _RUN_DRIFT)
            bias = self.number(step.get("bias", 0.0), f"run_drift.{kind}.bias", -1e3, 1e3)
            scale = self.number(step.get("scale", 0.0), f"run_drift.{kind}.scale", -0.01, 0.01)
            for sensor in built.values():
                if sensor.kind == kind:
                    # After every draw, so drift never changes what the seed gives the other parameters.
                    sensor.bias = sensor.bias + self.run_index * bias
                    sensor.scale = sensor.scale + self.run_index * scale
                    ages = ages or bias != 0.0 or scale != 0.0
        model = ErrorModel(str(self.path), self.layout, firmware, temperature, built, self.seed, ages)
        self.check_coverage(model)
        return model

    def models(self, items):
        if not isinstance(items, dict) or not items:
            self.fail("models", "must be a mapping of model name -> {accel: ..., gyro: ...}")
        out = {}
        for name, item in items.items():
            self.mapping(item, f"models.{key_text(name)}", KINDS)
            out[name] = {}
            for kind, spec in item.items():
                entry = f"models.{key_text(name)}.{kind}"
                self.mapping(spec, entry, _MODEL, sorted(_MODEL))
                out[name][kind] = {
                    "range": self.number(spec["range"], f"{entry}.range", 0, 1e6, True),
                    "lsb": 1.0 / self.number(spec["counts_per_unit"], f"{entry}.counts_per_unit", 0, 1e9, True),
                    "noise_rms": self.number(spec["noise_rms"], f"{entry}.noise_rms", 0, 1e3),
                }
        return out

    def draws(self, items):
        self.mapping(items, "draw", KINDS)
        out = {}
        for kind in KINDS:
            spec = self.mapping(items.get(kind, {}), f"draw.{kind}", _DRAW)
            out[kind] = {k: self.number(spec.get(k, 0.0), f"draw.{kind}.{k}", 0, 1e3) for k in _DRAW}
        return out

    def mounting(self, value, entry):
        if not isinstance(value, list) or len(value) != 3 or not all(isinstance(v, str) and v in _UNIT_AXES for v in value):
            self.fail(entry, f"{brief(value)} must list the unit axis of module x, y, z, each one of "
                             f"{', '.join(_UNIT_AXES)}")
        rotation = np.zeros((3, 3))
        for column, name in enumerate(value):
            row, sign = _UNIT_AXES[name]
            rotation[row, column] = sign
        if abs(np.linalg.det(rotation) - 1.0) > 1e-9:
            self.fail(entry, f"{brief(value)} is not a rotation (axes repeat, or it mirrors: det must be +1)")
        return rotation

    def sensor(self, name, item, models, draw):
        entry = f"sensors.{key_text(name)}"
        self.mapping(item, entry, _SENSOR, ("kind", "model", "channels"))
        kind = item["kind"]
        if kind not in KINDS:
            self.fail(f"{entry}.kind", f"{brief(kind)} is not allowed; allowed: {', '.join(KINDS)}")
        if not isinstance(item["model"], str) or item["model"] not in models or kind not in models[item["model"]]:
            self.fail(f"{entry}.model", f"{brief(item['model'])} has no {kind} figures in models "
                                        f"({', '.join(map(key_text, models))})")
        spec = models[item["model"]][kind]
        channels = self.mapping(item["channels"], f"{entry}.channels", AXES)
        if not channels:
            self.fail(f"{entry}.channels", "must map at least one of x, y, z to a layout field")
        names = self.layout.field_names
        pairs = []
        for axis, field_name in channels.items():
            if field_name not in names:
                self.fail(f"{entry}.channels.{axis}", f"{brief(field_name)} is not a field of the layout {self.layout.path}")
            index = names.index(field_name)
            if self.layout.fields[index].kind != kind:
                self.fail(f"{entry}.channels.{axis}", f"field {field_name} is {self.layout.fields[index].kind}, "
                                                      f"the sensor is {kind}")
            pairs.append((AXES.index(axis), index))
        temp_field = item.get("temperature")
        if temp_field is not None:
            if temp_field not in names or self.layout.fields[names.index(temp_field)].kind != "temp":
                self.fail(f"{entry}.temperature", f"{brief(temp_field)} is not a temp field of the layout")
            temp_field = names.index(temp_field)
        d = draw[kind]
        rng = self.rng

        def drawn(key, sigma, shape=(3,)):
            value = rng.normal(0.0, sigma, shape)  # always drawn, so one sensor's override keeps the others' draws
            return value if key not in item else None

        bias = drawn("bias", d["bias"])
        scale = drawn("scale", d["scale"])
        mis = drawn("misalignment", d["misalignment"], (3, 3))
        bias_tc = drawn("bias_tc", d["bias_tc"])
        scale_tc = drawn("scale_tc", d["scale_tc"])
        if mis is not None:
            np.fill_diagonal(mis, 0.0)
        else:
            mis = self.matrix(item["misalignment"], f"{entry}.misalignment")
            if np.any(np.diag(mis) != 0):
                self.fail(f"{entry}.misalignment", "the diagonal must be 0 (scale errors go in scale)")
        instability = self.mapping(item.get("bias_instability", {"sigma": 0.0, "tau_s": 100.0}),
                                   f"{entry}.bias_instability", {"sigma", "tau_s"}, ("sigma", "tau_s"))
        g_sens = self.matrix(item["g_sensitivity"], f"{entry}.g_sensitivity") if "g_sensitivity" in item \
            else np.zeros((3, 3))
        if kind != "gyro" and np.any(g_sens):
            self.fail(f"{entry}.g_sensitivity", "only a gyro has a sensitivity to acceleration")
        return SensorModel(
            name=name, kind=kind, model=item["model"], channels=tuple(pairs), temperature_field=temp_field,
            temperature_offset_c=self.number(item.get("temperature_offset_c", 0.0), f"{entry}.temperature_offset_c",
                                             -50, 50),
            mounting=self.mounting(item.get("mounting", ["+x", "+y", "+z"]), f"{entry}.mounting"),
            lever_arm_m=self.vector(item.get("lever_arm_m", 0.0), f"{entry}.lever_arm_m", 3, -10, 10),
            bias=bias if bias is not None else self.vector(item["bias"], f"{entry}.bias", 3, -1e6, 1e6),
            scale=scale if scale is not None else self.vector(item["scale"], f"{entry}.scale", 3, -0.5, 0.5),
            misalignment=mis,
            noise_rms=self.vector(item.get("noise_rms", spec["noise_rms"]), f"{entry}.noise_rms", 3, 0, 1e3),
            bias_tc=bias_tc if bias_tc is not None else self.vector(item["bias_tc"], f"{entry}.bias_tc", 3, -1e3, 1e3),
            scale_tc=scale_tc if scale_tc is not None else self.vector(item["scale_tc"], f"{entry}.scale_tc", 3, -1.0, 1.0),
            instability_sigma=self.number(instability["sigma"], f"{entry}.bias_instability.sigma", 0, 1e3),
            instability_tau_s=self.number(instability["tau_s"], f"{entry}.bias_instability.tau_s", 0, 1e9, True),
            random_walk=self.vector(item.get("bias_random_walk", 0.0), f"{entry}.bias_random_walk", 3, 0, 1e3),
            g_sensitivity=g_sens, range=spec["range"], lsb=spec["lsb"],
            flicker=self.vector(item.get("bias_flicker", 0.0), f"{entry}.bias_flicker", 3, 0, 1e3),
            flicker_band_s=self.band(item.get("bias_flicker_band_s", [0.005, 1.0e5]), f"{entry}.bias_flicker_band_s"))

    def band(self, value, entry):
        low, high = self.vector(value, entry, 2, 1e-4, 1e9)
        if not low < high:
            self.fail(entry, f"{brief(value)} must be [shortest, longest] correlation time in s, shortest first")
        return (float(low), float(high))

    def check_coverage(self, model):
        used = {}
        for name, sensor in model.sensors.items():
            for _, index in sensor.channels:
                field_name = self.layout.field_names[index]
                if index in used:
                    self.fail(f"sensors.{name}.channels", f"field {field_name} is already a channel of "
                                                          f"sensors.{used[index]}")
                used[index] = name
        for triad in self.layout.triads.values():
            for field_name, index in zip(triad.fields, triad.indices):
                if index not in used:
                    self.fail("sensors", f"field {field_name} of triad {triad.name} is not a channel of any sensor")
            k = np.array([model.linear_rows(i)[0] for i in triad.indices])
            if abs(np.linalg.det(k)) < 1e-6:
                self.fail("sensors", f"triad {triad.name}: its channels do not span three axes "
                                     f"(check the mountings of {', '.join(triad.fields)})")
