"""The whole simulated rig as a library: the ESP301 emulator, the sensor unit it carries, the truth file and the stable links.

    with SimulatedRig(RigOptions(table_link=tmp / "table", imu_link=tmp / "imu",
                                 truth_file=tmp / "truth.yaml", seed=3)) as rig:
        serial.Serial(rig.table_path, 19200, rtscts=True, timeout=0.5)   # the ESP301
        serial.Serial(rig.imu_path, 921600, timeout=0.5)                 # the frame stream
        rig.table (Esp301Emulator), rig.sensor (SensorUnitEmulator), rig.unit (SensorUnit),
        rig.model (ErrorModel), rig.layout
"""

import atexit
import os
import pathlib
from dataclasses import dataclass, field, replace

import numpy as np

from autocal_core.layout import default_layout_file, load_layout
# default_error_model_file lives with the error model (light to import: autocal checks it before a run).
from rig_sim.error_model import ErrorModelError, default_error_model_file, load_error_model  # noqa: F401
from rig_sim.esp301 import Esp301Config
from rig_sim.esp301_server import Esp301Emulator
from rig_sim.sensor_unit import LinkFaults, SensorUnit, SensorUnitEmulator

@dataclass
class RigOptions:
    """Everything that configures a simulated rig (the node's parameters map one to one)."""

    table_link: object = None            # stable path of the ESP301 port (a symlink), None: the bare pty
    imu_link: object = None              # stable path of the sensor stream
    layout_file: object = None           # None: imu_bridge's scc4.yaml
    error_model_file: object = None      # None: error_model_<layout stem>.yaml
    truth_file: object = None
    seed: int = 0
    run_index: int = 0                   # the unit's earlier runs: ages it by the error model's run_drift
    latitude_deg: float = 49.2
    heading_deg: float = 0.0
    mount: object = None                 # R_mount, 3x3 (None: identity)
    lever_arm_m: tuple = (0.0, 0.0, 0.0)  # the unit's offset from the axes' intersection, added to every sensor's
    inner_axis: int = 1
    outer_axis: int = 2
    internal_rate_hz: float = 0.0        # 0: the error model's
    decimation: int = 0
    filter_cutoff_hz: float = 0.0
    chunk_s: float = 0.02                # frames are computed and written in chunks of about this long
    link_faults: LinkFaults = field(default_factory=LinkFaults)
    esp301: Esp301Config = field(default_factory=Esp301Config)


class SimulatedRig:
    """Both emulators on one clock, started and stopped together."""

    def __init__(self, options=None):

        self.options = options or RigOptions()
        opts = self.options
        layout_file = pathlib.Path(opts.layout_file) if opts.layout_file else default_layout_file()
        self.layout = load_layout(layout_file)
        model_file = (pathlib.Path(opts.error_model_file) if opts.error_model_file
                      else default_error_model_file(layout_file))
        self.model = load_error_model(model_file, self.layout, seed=opts.seed, run_index=opts.run_index)
        self._apply_overrides()
        self.table = Esp301Emulator(replace(opts.esp301, seed=opts.seed), link_path=opts.table_link)
        self.unit = None
        self.sensor = None

    def _apply_overrides(self):
        opts, model = self.options, self.model
        fw = model.firmware
        fw = replace(fw, internal_rate_hz=opts.internal_rate_hz or fw.internal_rate_hz,
                     decimation=int(opts.decimation or fw.decimation),
                     filter_cutoff_hz=opts.filter_cutoff_hz or fw.filter_cutoff_hz)
        if fw.filter_cutoff_hz >= fw.internal_rate_hz / 2:
            raise ValueError(f"filter_cutoff_hz {fw.filter_cutoff_hz} must be below half the internal rate "
                             f"{fw.internal_rate_hz} Hz")
        model.firmware = fw
        if opts.mount is not None:
            mount = np.asarray(opts.mount, dtype=float).reshape(-1)
            if mount.size != 9:
                raise ValueError(f"mount {opts.mount!r} must be a 3x3 rotation (9 numbers, row-major)")
            mount = mount.reshape(3, 3)
            if not np.allclose(mount @ mount.T, np.eye(3), atol=1e-6) or np.linalg.det(mount) < 0:
                raise ValueError(f"mount {mount.tolist()} is not a rotation (orthonormal, det +1)")
            opts.mount = mount
        offset = np.asarray(opts.lever_arm_m, dtype=float)
        if offset.shape != (3,):
            raise ValueError(f"lever_arm_m {opts.lever_arm_m!r} must be three numbers (m)")
        for sensor in model.sensors.values():
            sensor.lever_arm_m = sensor.lever_arm_m + offset

    def start(self):
        """Starts the table, then the sensor unit on the same clock; returns (table_path, imu_path)."""
        for link in (self.options.table_link, self.options.imu_link, self.options.truth_file):
            if link:
                pathlib.Path(link).parent.mkdir(parents=True, exist_ok=True)
        opts = self.options
        atexit.register(self.stop)  # whatever ends the process (even a signal mid-start), the links go
        self.table.start()
        try:
            self.unit = SensorUnit(self.layout, self.model, self.table, opts.inner_axis, opts.outer_axis,
                                   opts.latitude_deg, opts.heading_deg, opts.mount, seed=opts.seed)
            self.sensor = SensorUnitEmulator(self.unit, link_path=opts.imu_link, faults=opts.link_faults,
                                             truth_file=opts.truth_file, chunk_s=opts.chunk_s, seed=opts.seed)
            self.sensor.start()
        except BaseException:
            self.table.stop()
            raise
        return self.table_path, self.imu_path

    def stop(self):
        """Stops both emulators, removes their links and writes the final truth file."""
        atexit.unregister(self.stop)
        if self.sensor is not None:
            self.sensor.stop()
        self.table.stop()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    @property
    def table_path(self):
        return self.table.path

    @property
    def imu_path(self):
        return self.sensor.path if self.sensor else None

    def truth(self):
        return self.sensor.truth()


def remove_stale_link(path):
    """Removes a dangling symlink left by a killed simulator (never a real file or device)."""
    if path and os.path.islink(path) and not os.path.exists(path):
        os.unlink(path)
