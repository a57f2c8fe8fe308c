"""The rig_sim executable: runs the simulated rig (ESP301 + sensor unit on pseudo-terminals) until stopped."""

import faulthandler
import signal
from dataclasses import replace

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from autocal_core import teardown
from autocal_core.layout import default_layout_file
from autocal_core.params import Param, declare
from rig_sim.esp301 import Esp301Config
from rig_sim.esp301_server import FAULT_MODES
from rig_sim.rig import RigOptions, SimulatedRig
from rig_sim.sensor_unit import FAULT_KINDS, LinkFaults

LINK_FAULT_PARAMETERS = {f"fault_{kind}": kind for kind in FAULT_KINDS}
TABLE_FAULTS = tuple("" if m is None else m for m in FAULT_MODES)
# Parameters that may change while running; the others shape the rig and need a restart.
LIVE = {"table_fault", "reconnect_down_s", *LINK_FAULT_PARAMETERS}


PARAMS = (
    Param("table_link", "/tmp/autocal_sim/table", "stable path (symlink) of the ESP301's pty"),
    Param("imu_link", "/tmp/autocal_sim/imu", "stable path (symlink) of the sensor unit's pty"),
    Param("layout_file", "", "frame layout YAML; empty: autocal_core's layouts/scc4.yaml"),
    Param("error_model_file", "", "error model YAML; empty: rig_sim's error_model_<layout>.yaml"),
    Param("truth_file", "/tmp/autocal_sim/truth.yaml", "ground truth YAML (empty: none)"),
    Param("seed", 0, "seed of the error model's draws, the noise and the faults",
          (0, 2 ** 31 - 1)),
    Param("run_index", 0, "the unit's earlier runs: each adds the error model's run_drift (0: as drawn)",
          (0, 1_000_000)),
    Param("latitude_deg", 49.2, "latitude of the rig (Earth rate), deg", (-90, 90)),
    Param("heading_deg", 0.0, "azimuth of the table's x (outer axis), deg clockwise from north",
          (-360, 360)),
    Param("mount", [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
          "R_mount, row-major 3x3: sensor axes in platter axes (docs/kinematics.md)"),
    Param("lever_arm_m", [0.0, 0.0, 0.0], "unit's offset from the axes' intersection, m, "
                                          "added to every sensor's (centripetal acceleration)"),
    Param("inner_axis", 1, "ESP301 axis of the inner axis", (1, 3)),
    Param("outer_axis", 2, "ESP301 axis of the outer axis", (1, 3)),
    Param("internal_rate_hz", 0.0, "internal sampling rate; 0: the error model's (500 Hz)",
          (0, 20000)),
    Param("decimation", 0, "samples averaged per frame; 0: the error model's (10)",
          (0, 1000)),
    Param("filter_cutoff_hz", 0.0, "Butterworth cutoff; 0: the error model's (5 Hz)",
          (0, 10000)),
    Param("chunk_s", 0.02, "frames are computed and written in chunks of about this long",
          (0.001, 0.5)),
    Param("reply_latency_s", 0.001, "ESP301 reply latency, s", (0, 5)),
    Param("slow_reply_probability", 0.0, "share of ESP301 replies that stall slow_reply_s",
          (0, 1)),
    Param("slow_reply_s", 0.33, "length of a stalled ESP301 reply, s", (0, 10)),
    Param("lost_reply_probability", 0.0, "share of ESP301 replies lost at random", (0, 1)),
    Param("garbled_reply_probability", 0.0, "share of ESP301 replies garbled at random",
          (0, 1)),
    Param("stall_after_limit_s", 3.0, "ESP301 silence after a limit hit (stall_after_limit), s",
          (0, 30)),
    Param("motors_on", False, "ESP301 motor power at power-up (the real one starts off)"),
    Param("table_fault", "", f"ESP301 fault mode: {', '.join(repr(m) for m in TABLE_FAULTS)}"),
    *(Param(name, 0.0, f"probability per frame of {kind.replace('_', ' ')}", (0, 1))
      for name, kind in LINK_FAULT_PARAMETERS.items()),
    Param("reconnect_down_s", 0.5, "how long the sensor port stays away on a reconnect, s",
          (0, 60)),
)


class RigSimNode(Node):
    """Declares the rig's parameters, starts the SimulatedRig, and serves fault changes at run time."""

    def __init__(self):
        super().__init__("rig_sim")
        declare(self, PARAMS)
        self.rig = None
        try:
            self.rig = SimulatedRig(self._options())
            table_path, imu_path = self.rig.start()
            self._apply_table_fault(self.get_parameter("table_fault").value)
            fw = self.rig.model.firmware
            self.get_logger().info(
                f"table (ESP301) at {table_path}, sensor unit ({self.rig.layout.frame_id.decode()}, "
                f"{fw.internal_rate_hz:g} Hz internal, {fw.frame_rate_hz:g} Hz frames) at {imu_path}, "
                f"truth {self.get_parameter('truth_file').value or '(none)'}")
        except (ValueError, OSError) as exc:  # ErrorModelError and LayoutError are ValueErrors naming file and entry
            self.get_logger().error(f"simulated rig not started: {exc}")
            self.shutdown()
        except BaseException:  # a signal during start-up: never leave links and ptys behind
            self.shutdown()
            raise
        self.add_on_set_parameters_callback(self._on_set)

    def _value(self, name):
        return self.get_parameter(name).value

    def _options(self):
        mount = list(self._value("mount"))
        if len(mount) != 9:
            raise ValueError(f"parameter mount: {len(mount)} numbers, allowed: 9 (row-major 3x3)")
        lever = list(self._value("lever_arm_m"))
        if len(lever) != 3:
            raise ValueError(f"parameter lever_arm_m: {len(lever)} numbers, allowed: 3 (x, y, z in m)")
        if self._value("inner_axis") == self._value("outer_axis"):
            raise ValueError("parameters inner_axis and outer_axis must name two different ESP301 axes")
        esp = replace(Esp301Config(), reply_latency_s=self._value("reply_latency_s"),
                      slow_reply_probability=self._value("slow_reply_probability"),
                      slow_reply_s=self._value("slow_reply_s"),
                      lost_reply_probability=self._value("lost_reply_probability"),
                      garbled_reply_probability=self._value("garbled_reply_probability"),
                      stall_after_limit_s=self._value("stall_after_limit_s"),
                      motors_on=self._value("motors_on"))
        return RigOptions(
            table_link=self._value("table_link") or None, imu_link=self._value("imu_link") or None,
            layout_file=self._value("layout_file") or default_layout_file(),
            error_model_file=self._value("error_model_file") or None,
            truth_file=self._value("truth_file") or None, seed=self._value("seed"),
            run_index=self._value("run_index"),
            latitude_deg=self._value("latitude_deg"), heading_deg=self._value("heading_deg"),
            mount=[mount[0:3], mount[3:6], mount[6:9]], lever_arm_m=tuple(lever),
            inner_axis=self._value("inner_axis"), outer_axis=self._value("outer_axis"),
            internal_rate_hz=self._value("internal_rate_hz"), decimation=self._value("decimation"),
            filter_cutoff_hz=self._value("filter_cutoff_hz"), chunk_s=self._value("chunk_s"),
            link_faults=self._link_faults({}), esp301=esp)

    def _link_faults(self, changes):
        values = {kind: changes.get(name, self._value(name)) for name, kind in LINK_FAULT_PARAMETERS.items()}
        return LinkFaults(reconnect_down_s=changes.get("reconnect_down_s", self._value("reconnect_down_s")),
                          **values)

    def _apply_table_fault(self, mode):
        if mode not in TABLE_FAULTS:
            raise ValueError(f"parameter table_fault: {mode!r}, allowed: {', '.join(repr(m) for m in TABLE_FAULTS)}")
        if self.rig is not None:
            self.rig.table.set_fault(mode or None)

    def _on_set(self, parameters):
        changes = {p.name: p.value for p in parameters}
        fixed = sorted(set(changes) - LIVE)
        if fixed:
            return SetParametersResult(successful=False, reason=f"{', '.join(fixed)}: restart the node to change; "
                                                                f"live parameters: {', '.join(sorted(LIVE))}")
        try:
            if "table_fault" in changes:
                self._apply_table_fault(changes["table_fault"])
            faults = self._link_faults(changes)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if self.rig is not None and self.rig.sensor is not None:
            self.rig.sensor.set_link_faults(faults)
        return SetParametersResult(successful=True)

    def shutdown(self):
        """Stops the rig: links and ptys removed, final truth file written."""
        if self.rig is not None:
            rig, self.rig = self.rig, None
            rig.stop()


def main(args=None):
    faulthandler.register(signal.SIGUSR1)  # kill -USR1 <pid> prints every thread's stack
    # rclpy's signal handlers (SIGINT and SIGTERM) end the spin, so the links and ptys are always removed.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    node = None
    try:
        node = RigSimNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise  # a real failure; a signal during start-up only leaves an invalid context behind
    finally:
        if node is not None:
            node.shutdown()     # the links and ptys are removed first
        teardown.bounded(lambda: (node is not None and node.destroy_node(), rclpy.try_shutdown()), "rig_sim")
    teardown.leave()
