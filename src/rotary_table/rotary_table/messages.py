"""What the table node publishes, built from the table core's snapshot: its state, the joints and the diagnostics."""

import math

from calib_interfaces.msg import TableState
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState


def _f(value):
    return f"{value:.4f}"


def table_state(snap, inner, outer, stamp):
    """(TableState, JointState) of a snapshot; no JointState before the first poll has read the axes."""
    msg = TableState()
    msg.header.stamp = stamp
    msg.connected = snap.connected
    joints = None
    if snap.status is not None:
        i, o = snap.status[inner], snap.status[outer]
        msg.inner_position, msg.outer_position = i.position, o.position
        msg.inner_velocity, msg.outer_velocity = i.velocity, o.velocity
        msg.inner_moving, msg.outer_moving = not i.done, not o.done
        msg.motors_on = i.motor_on and o.motor_on
        joints = JointState()
        joints.header.stamp = stamp
        joints.name = ["inner_axis", "outer_axis"]
        joints.position = [math.radians(i.position), math.radians(o.position)]
        joints.velocity = [math.radians(i.velocity), math.radians(o.velocity)]
    msg.outer_wrap = snap.wrap
    msg.active_goal = snap.active_goal
    msg.last_error_code, msg.last_error_text = snap.last_error
    msg.stop_count = snap.stops
    return msg, joints


def diagnostic_status(snap, params, cable_wrap):
    """The table's DiagnosticStatus: ERROR while not connected, WARN after a controller error or before home."""
    status = DiagnosticStatus(name="rotary_table: ESP301 table", hardware_id=params["port"])
    code, text = snap.last_error
    if not snap.connected:
        status.level, status.message = DiagnosticStatus.ERROR, f"not connected: {text or 'connecting'}"
    elif code:
        status.level, status.message = DiagnosticStatus.WARN, f"last controller error {code}: {text}"
    elif not snap.homed and params["require_home"]:
        status.level, status.message = DiagnosticStatus.WARN, "connected, not homed"
    else:
        status.level, status.message = DiagnosticStatus.OK, "connected"
    ident = snap.identity
    values = {
        "port": params["port"], "baud": str(params["baud"]),
        "connected": str(snap.connected), "homed": str(snap.homed),
        "version": ident.version if ident else "", "stages": str(ident.stages) if ident else "",
        "outer_wrap": _f(snap.wrap), "outer_wrap_low": _f(snap.wrap_low),
        "outer_wrap_high": _f(snap.wrap_high), "cable_wrap": _f(cable_wrap),
        "last_error_code": str(code), "last_error_text": text,
        "active_goal": snap.active_goal, "connections": str(snap.connections),
        "transactions": str(snap.transactions),
    }
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status
