"""ROS-free driver of the Newport ESP301 motion controller over its serial link (docs/esp301.md)."""

from __future__ import annotations

import math
import re
import threading
import time
from dataclasses import dataclass

import serial

__all__ = [
    "BAUD_RATES", "Esp301", "Esp301Error", "ControllerError", "NoReplyError", "GarbledReplyError",
    "PortError", "AxisStatus", "Identity", "AxisSettings", "TRAJECTORY_MODES", "ERROR_TEXTS",
]

BAUD_RATES = (19200, 921600)
# TJ numbering (inferred in docs/esp301.md): 1 trapezoidal, 2 S-curve.
TRAJECTORY_MODES = {"trapezoidal": 1, "s_curve": 2}
MAX_LINE = 80
# A query whose reply is lost or garbled on the line is asked again this many times (in the soak, seed 113
# lost a TB? reply and its one retry: 0.4 % of replies hit, a few thousand a run) before the link is lost.
RETRIES = 2
_ERROR_REPLY = re.compile(r"^(\d+)\s*,\s*(-?\d+)\s*,\s*(.*)$")
_QUIET = 0.03


def _is_marker(text):
    return text.upper().startswith("ESP")


# Reads wait at most this long at a time, so a deadline shorter than the time-out is kept.
_READ_SLICE = 0.02
# Our own codes for link failures, outside the controller's (0..999) range.
NO_REPLY = -1
GARBLED = -2
PORT_LOST = -3

ERROR_TEXTS = {
    0: "NO ERROR DETECTED", 1: "PCI COMMUNICATION TIME-OUT", 2: "RS-232 COMMUNICATION TIME-OUT",
    4: "EMERGENCY STOP ACTIVATED", 6: "COMMAND DOES NOT EXIST", 7: "PARAMETER OUT OF RANGE",
    8: "CABLE INTERLOCK ERROR", 9: "AXIS NUMBER OUT OF RANGE", 27: "COMMAND NOT ALLOWED",
    37: "AXIS NUMBER MISSING", 38: "COMMAND PARAMETER MISSING",
}


class Esp301Error(Exception):
    """Anything that went wrong talking to the controller; code and text say what."""

    def __init__(self, code, text, command=None):
        self.code = int(code)
        self.text = str(text)
        self.command = command
        where = f" (after {command!r})" if command else ""
        super().__init__(f"ESP301 error {self.code}: {self.text}{where}")


class ControllerError(Esp301Error):
    """An error the controller reported in its FIFO (TB?): code, servo timestamp and its own text."""

    def __init__(self, code, text, command=None, timestamp=None, more=()):
        super().__init__(code, text, command)
        self.timestamp = timestamp
        # Further errors drained from the FIFO in the same go, oldest first.
        self.more = tuple(more)

    @property
    def axis(self):
        """The axis an axis error (100 * axis + n) belongs to, else None."""
        return self.code // 100 if self.code >= 100 else None


class NoReplyError(Esp301Error):
    """A query got no reply within the read time-out."""

    def __init__(self, command, timeout):
        super().__init__(NO_REPLY, f"NO REPLY WITHIN {timeout:.3g} S", command)


class GarbledReplyError(Esp301Error):
    """A reply that is not what the query answers (not ASCII, not a number, too long)."""

    def __init__(self, command, reply):
        super().__init__(GARBLED, f"GARBLED REPLY {reply!r}", command)
        self.reply = reply


class PortError(Esp301Error):
    """The serial port could not be opened, or vanished."""

    def __init__(self, text, command=None):
        super().__init__(PORT_LOST, f"PORT: {text}", command)


@dataclass(frozen=True)
class AxisStatus:
    """One poll of an axis: actual position (deg), actual velocity (deg/s), motion done, motor on."""

    axis: int
    position: float
    velocity: float
    done: bool
    motor_on: bool


@dataclass(frozen=True)
class Identity:
    """What the controller says it is: firmware version and, per axis, the stage model and serial."""

    version: str
    stages: dict


@dataclass(frozen=True)
class AxisSettings:
    """What the start-up sequence sends to an axis (deg, deg/s, deg/s^2, deg/s^3)."""

    max_speed: float
    max_accel: float
    speed: float
    accel: float
    decel: float
    jerk: float
    trajectory: str = "trapezoidal"
    left_limit: float | None = None
    right_limit: float | None = None


def format_number(value):
    """A parameter as the controller takes it: fixed point, at most 4 decimals, no trailing zeros."""
    # Short, fixed-point replies keep lines well under 80 characters and exact to the controller's 4 decimals.
    text = f"{float(value):.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _axes(axes):
    """One axis number or several, as a tuple."""
    return (int(axes),) if isinstance(axes, int) else tuple(axes)


class Esp301:
    """The controller on a serial port: one transaction at a time, errors drained and raised typed.

    Every method is thread-safe. `abort()` alone bypasses the transaction lock: AB has no reply, so
    writing it between a query and its reply cannot confuse the pairing, and the big red button must
    not wait behind a query that is timing out.
    """

    def __init__(self, port, baud=19200, timeout=0.5, write_timeout=0.5, rtscts=True, open_port=True):
        if baud not in BAUD_RATES:
            raise ValueError(f"baud must be one of {BAUD_RATES}, got {baud!r}")
        self.port = port
        self.baud = baud
        self.timeout = float(timeout)
        self.write_timeout = float(write_timeout)
        self.rtscts = rtscts
        self._serial = None
        self._buffer = bytearray()
        self._lock = threading.RLock()
        self._write_lock = threading.RLock()
        self._resync = False
        self._late_errors = []
        self.startup_errors = []
        self.transactions = 0
        self.lost_replies = 0       # replies lost or garbled once and asked for again (query)
        if open_port:
            self.open()

    # ---- link -------------------------------------------------------------------------------

    def open(self):
        """Opens the port (8N1, RTS/CTS); raises PortError when it cannot."""
        with self._lock:
            self.close()
            try:
                self._serial = serial.Serial(
                    self.port, self.baud, bytesize=serial.EIGHTBITS, parity=serial.PARITY_NONE,
                    stopbits=serial.STOPBITS_ONE, rtscts=self.rtscts, timeout=_READ_SLICE,
                    write_timeout=self.write_timeout)
            except (serial.SerialException, OSError, ValueError) as exc:
                self._serial = None
                raise PortError(f"cannot open {self.port}: {exc}") from exc
            self._buffer.clear()
            self._resync = False

    def close(self):
        with self._write_lock:
            port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    @property
    def is_open(self):
        return self._serial is not None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _lost(self, exc, command):
        self.close()
        return PortError(f"{self.port} lost: {exc}", command)

    def _write(self, line, guard=None):
        """Writes one line. guard: called under the write lock just before the line leaves; it raises to keep
        the line unsent (abort(before) runs under the same lock: a motion command cannot follow an AB it did
        not see)."""
        data = (line + "\r").encode("ascii")
        with self._write_lock:
            if guard is not None:
                guard()
            port = self._serial
            if port is None:
                raise PortError(f"{self.port} is not open", line)
            try:
                port.write(data)
            except (serial.SerialException, OSError) as exc:
                raise self._lost(exc, line) from exc

    def _read_line(self, command, timeout=None):
        """One CR LF-terminated reply, without its terminator; NoReplyError after the time-out."""
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        port = self._serial
        if port is None:
            raise PortError(f"{self.port} is not open", command)
        while True:
            end = self._buffer.find(b"\n")
            if end >= 0:
                raw = bytes(self._buffer[:end + 1])
                del self._buffer[:end + 1]
                return raw
            if len(self._buffer) > 4 * MAX_LINE:
                raw = bytes(self._buffer)
                self._buffer.clear()
                return raw
            left = deadline - time.monotonic()
            try:
                if left <= 0:
                    # Past the deadline only what has already arrived counts: a thread that did not run
                    # for a while (a loaded machine) must not call a reply sitting in the buffer lost.
                    chunk = port.read(port.in_waiting) if port.in_waiting else b""
                    if not chunk:
                        raise NoReplyError(command, timeout)
                else:
                    chunk = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial's read on a port closed under it by another thread.
                raise self._lost(exc, command) from exc
            self._buffer += chunk

    def _decode(self, command, raw):
        if not raw.endswith(b"\r\n") or len(raw) > MAX_LINE + 2:
            raise GarbledReplyError(command, raw)
        try:
            text = raw[:-2].decode("ascii")
        except UnicodeDecodeError:
            raise GarbledReplyError(command, raw) from None
        if not text.isprintable():
            raise GarbledReplyError(command, raw)
        return text.strip()

    # ---- transactions -----------------------------------------------------------------------

    def _transact(self, line, reply, guard=None):
        with self._lock:
            if self._resync:
                self._sync()
            self.transactions += 1
            self._write(line, guard)
            if not reply:
                return None
            try:
                while True:
                    text = self._decode(line, self._read_line(line))
                    # A sync marker answered late is recognisable: skip it, the real reply follows.
                    if line == "VE?" or not _is_marker(text):
                        return text
            except (NoReplyError, GarbledReplyError):
                # A late or broken reply may still be on its way: never pair it with the next query.
                self._resync = True
                raise

    def _sync(self):
        """Re-pairs queries with replies: VE? as a marker, then what trails it; late errors are kept."""
        self._write("VE?")
        deadline = time.monotonic() + self.timeout
        marker = False
        while True:
            left = deadline - time.monotonic()
            if marker:
                # Replies of a backlog come within milliseconds of each other: drain until quiet.
                left = min(left, _QUIET)
            if left <= 0:
                if marker:
                    self._resync = False
                    return
                raise NoReplyError("VE?", self.timeout)
            try:
                raw = self._read_line("VE?", left)
            except NoReplyError:
                if marker:
                    self._resync = False
                    return
                raise
            text = raw.strip().decode("ascii", errors="replace")
            if _is_marker(text):
                marker = True
                continue
            # A TB? that timed out during a stall answers later: its error must not be lost.
            match = _ERROR_REPLY.match(text)
            if match and int(match.group(1)) != 0:
                self._late_errors.append((int(match.group(1)), int(match.group(2)), match.group(3)))

    def send(self, *commands, check=True, guard=None):
        """Sends setters (joined on one line with ';') and, with check, drains the error FIFO.

        Raises ControllerError with the first error the controller reports; guard: see _write.
        """
        line = ";".join(commands)
        if len(line) > MAX_LINE:
            raise ValueError(f"command line longer than {MAX_LINE} characters: {line!r}")
        self._transact(line, reply=False, guard=guard)
        if check:
            self.check(line)

    def query(self, command):
        """One query, one reply line; a silent controller is asked TB? for why.

        A reply lost or garbled on the line (the controller then answers TB? with no error) is asked
        for again, up to RETRIES times: queries only read, so asking again changes nothing. A controller
        that stays silent or garbled raises, and the caller treats the link as lost.
        """
        try:
            return self._transact(command, reply=True)
        except GarbledReplyError as garbled:
            return self._ask_again(command, garbled)
        except NoReplyError as silent:
            # A bad query gets no reply: the FIFO knows the reason, if the controller still talks.
            try:
                self.check(command)
            except ControllerError:
                raise
            except Esp301Error:
                raise silent from None
            return self._ask_again(command, silent)

    def _ask_again(self, command, first):
        """The further tries of a query; when they fail too, the first try's error (its cause) is raised."""
        for _ in range(RETRIES):
            self.lost_replies += 1
            try:
                return self._transact(command, reply=True)
            except (NoReplyError, GarbledReplyError):
                continue
        raise first from None

    def query_number(self, command):
        return self._query_parsed(command, _number_of)

    def query_flag(self, command):
        return self._query_parsed(command, _flag_of)

    def _query_parsed(self, command, parse):
        """A query whose reply must parse; a reply garbled once is asked for again (see query)."""
        reply = self.query(command)
        value = parse(reply)
        if value is not None:
            return value
        self._resync = True
        first = GarbledReplyError(command, reply)
        self.lost_replies += 1
        try:
            value = parse(self.query(command))
        except (NoReplyError, GarbledReplyError):
            raise first from None
        if value is None:
            self._resync = True
            raise first
        return value

    def read_error(self):
        """Pops one FIFO entry with TB?: (code, timestamp, text); code 0 when the FIFO is empty.

        A TB? reply lost or garbled is asked for again, up to RETRIES times (the entry it popped is gone
        with it; the next one, or 0, answers); when every try fails, the first failure is raised.
        """
        first = None
        for _ in range(1 + RETRIES):
            try:
                reply = self._transact("TB?", reply=True)
            except (NoReplyError, GarbledReplyError) as exc:
                first = first or exc
                self.lost_replies += 1
                continue
            parts = [p.strip() for p in reply.split(",", 2)]
            try:
                code = int(parts[0])
                stamp = int(parts[1]) if len(parts) > 1 else None
            except ValueError:
                self._resync = True
                first = first or GarbledReplyError("TB?", reply)
                self.lost_replies += 1
                continue
            text = parts[2] if len(parts) > 2 else ERROR_TEXTS.get(code, "")
            return code, stamp, text
        self.lost_replies -= 1   # the last failure was not asked again
        raise first

    def errors(self, limit=12):
        """Drains the FIFO (10 deep): every pending (code, timestamp, text), oldest first."""
        with self._lock:
            if self._resync:
                self._sync()
            found, self._late_errors = self._late_errors, []
            for _ in range(limit):
                code, stamp, text = self.read_error()
                if code == 0:
                    break
                found.append((code, stamp, text))
        return found

    def check(self, command=None):
        """Drains the FIFO and raises ControllerError for the first error in it."""
        found = self.errors()
        if found:
            (code, stamp, text), more = found[0], found[1:]
            raise ControllerError(code, text, command, stamp, more)

    # ---- the controller ---------------------------------------------------------------------

    def abort(self, before=None):
        """AB: emergency stop of every axis, written at once, not queued behind a transaction.

        before: called under the write lock just before AB leaves (the table counts its stop there, so that a
        motion command's guard sees it: the command leaves before this AB or not at all)."""
        self._write("AB", guard=before)

    def shutdown(self, axes, abort=True, timeout=None):
        """Leaves the controller standing and closes the port; nothing can be sent after it.

        abort: AB at once (a goal was running), and again once the transaction in flight has ended,
        in case it was a motion command; else ST on the given axes. timeout: how long to wait for
        that transaction (default: twice the read time-out).
        """
        if abort:
            try:
                self.abort()
            except Esp301Error:
                pass
        held = self._lock.acquire(timeout=2 * self.timeout if timeout is None else timeout)
        try:
            if abort:
                self.abort()
            else:
                self.stop(axes, check=False)
        except Esp301Error:
            pass
        finally:
            self.close()
            if held:
                self._lock.release()

    def stop(self, axes, check=True):
        """ST on the given axes (one or several) on one line: each decelerates with its AG and stops."""
        self.send(*(f"{a}ST" for a in _axes(axes)), check=check)

    def identify(self, axes):
        version = self.query("VE?")
        if not version.upper().startswith("ESP"):
            self._resync = True
            raise GarbledReplyError("VE?", version)
        return Identity(version, {a: self.query(f"{a}ID?") for a in axes})

    def start_up(self, settings):
        """The start-up sequence: VE?/ID?, drain old errors, degrees, limits, profile, motor on.

        settings: {axis: AxisSettings}. Returns the Identity.
        """
        axes = sorted(settings)
        with self._lock:
            identity = self.identify(axes)
            # Errors from before this connection: kept for the caller to report, not raised.
            self.startup_errors = self.errors()
            for axis in axes:
                s = settings[axis]
                self.send(f"{axis}SN7")
                self.send(f"{axis}VU{format_number(s.max_speed)}", f"{axis}AU{format_number(s.max_accel)}")
                self.send(f"{axis}TJ{TRAJECTORY_MODES[s.trajectory]}")
                self.set_profile(axis, s.speed, s.accel, s.decel, s.jerk)
                if s.left_limit is not None:
                    self.send(f"{axis}SL{format_number(s.left_limit)}", f"{axis}SR{format_number(s.right_limit)}")
                self.send(f"{axis}MO")
        return identity

    @staticmethod
    def profile_commands(axis, speed, accel, decel, jerk=None):
        cmds = [f"{axis}VA{format_number(speed)}", f"{axis}AC{format_number(accel)}", f"{axis}AG{format_number(decel)}"]
        if jerk:
            cmds.append(f"{axis}JK{format_number(jerk)}")
        return cmds

    def set_profile(self, axis, speed, accel, decel, jerk=None):
        self.send(*self.profile_commands(axis, speed, accel, decel, jerk))

    def send_all(self, commands, guard=None):
        """Setters on as few lines as MAX_LINE allows, then one drain of the error FIFO (a goal's preamble: one
        round trip, not one per line). Raises ControllerError with the first error any of them caused."""
        lines, line = [], ""
        for command in commands:
            joined = f"{line};{command}" if line else command
            if line and len(joined) > MAX_LINE:
                lines.append(line)
                joined = command
            line = joined
        if line:
            lines.append(line)
        for text in lines:
            self.send(text, check=False, guard=guard)
        self.check(";".join(lines))

    def prepare(self, axes, profiles=()):
        """MO on the axes and the motion profiles (axis, speed, accel, decel, jerk) given: send_all."""
        commands = [f"{a}MO" for a in _axes(axes)]
        for profile in profiles:
            commands += self.profile_commands(*profile)
        self.send_all(commands)

    def set_speed(self, axis, speed):
        self.send(f"{axis}VA{format_number(speed)}")

    def move_absolute(self, axis, position, guard=None):
        self.send(f"{axis}PA{format_number(position)}", guard=guard)

    def move_relative(self, axis, distance, guard=None):
        self.send(f"{axis}PR{format_number(distance)}", guard=guard)

    def move_indefinitely(self, axis, direction, guard=None):
        self.send(f"{axis}MV{'+' if direction >= 0 else '-'}", guard=guard)

    def home(self, axes, mode=1, guard=None):
        """OR on the given axes (one or several) on one line: the home searches start together."""
        self.send(*(f"{a}OR{int(mode)}" for a in _axes(axes)), guard=guard)

    def start_motion(self, absolute=None, indefinite=None, guard=None):
        """Starts several axes on one line, so they start together.

        absolute: {axis: position} (PA); indefinite: {axis: direction} (MV, the sign of direction); guard: see
        _write.
        """
        commands = [f"{a}PA{format_number(p)}" for a, p in (absolute or {}).items()]
        commands += [f"{a}MV{'+' if d >= 0 else '-'}" for a, d in (indefinite or {}).items()]
        self.send(*commands, guard=guard)

    def define_position(self, axis, position):
        self.send(f"{axis}DH{format_number(position)}")

    def motor_on(self, axes):
        """MO on the given axes (one or several) on one line."""
        self.send(*(f"{a}MO" for a in _axes(axes)))

    def motor_off(self, axes):
        self.send(*(f"{a}MF" for a in _axes(axes)))

    def position(self, axis):
        return self.query_number(f"{axis}TP")

    def velocity(self, axis):
        return self.query_number(f"{axis}TV")

    def motion_done(self, axis):
        return self.query_flag(f"{axis}MD?")

    def motor_is_on(self, axis):
        return self.query_flag(f"{axis}MO?")

    def status(self, axis):
        """One poll of an axis under one lock hold, so the four figures belong together.

        MD? is read first: a move that ends between two of the queries then reads as still moving,
        never as done at a position read before its end.
        """
        with self._lock:
            done = self.motion_done(axis)
            position, velocity = self.position(axis), self.velocity(axis)
            return AxisStatus(axis, position, velocity, done, self.motor_is_on(axis))


def _number_of(reply):
    """The first number of a reply, or None when it is not one (a garbled reply)."""
    try:
        value = float(reply.split(",")[0])
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _flag_of(reply):
    """A 0/1 reply as a bool, or None when it is neither."""
    return {"0": False, "1": True}.get(reply)
