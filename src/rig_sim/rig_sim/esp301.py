"""The ESP301's command interpreter: lines in, replies out, axes in motion on an injected clock (no I/O).

    controller = Controller(Esp301Config(), clock=time.monotonic, wait=None)
    controller.handle("1MO;1PA10;1TP")    # -> ["0.0000"] (the move has just begun): one line's replies
    controller.execute(line, reply)       # the same, reply(text) called once per answered query
    controller.axis_state(axis, t=None)   # (position, velocity, moving) as TP/TV/MD read
    controller.axis_motion(axis, t, physical=False) -> (position, velocity, acceleration)
    controller.extremes(axis)             # (min, max) physical angle ever reached
    controller.commands                   # [(time, "1PA10"), ...] every command with its instant
    controller.errors()                   # the error FIFO [(code, text), ...] without popping it

`clock()` is the time every command takes effect at; `wait(t)` is called where the line must
block until t (WT, WS) and defaults to sleeping on time.monotonic. rig_sim.esp301_server puts the
interpreter on a pseudo-terminal (and injects the link faults).

Protocol (docs/esp301.md): CR-terminated lines (LF ignored), `;`-separated commands,
case and spaces ignored, `[axis]MN[param][,param]`; setters are silent, a query answers one
CR LF line; axis 0 = all axes. Bad commands and bad queries get silence plus an error in the
10-deep FIFO (`TE?`, `TB?`; when full, newer errors are dropped). Axis errors are
100 * axis + n. Implemented: PA PR MV ST AB OR DH MO MF VA AC AG JK TJ VU AU SL SR SN FP TP TV
DP DV MD TS TE TB ID VE WS WT. Behaviour chosen where the manual is silent (documented
here, check on the real controller): motors are off at power-up; motion with the motor off
raises n=13; PA/PR beyond SL/SR is refused with n=06/07, and an axis reaching a limit while
moving (MV, retarget) stops at once on it with n=06/07; DH redefines the reading, not the
stage; OR drives the stage at VA to the nearest home switch (one a turn, at physical multiples
of `home_period` from where it started: no unwinding, so a cable can stay wound), spends
`home_search_s` there, and reads 0 (MD reads 0 while homing, motion commands raise n=30, ST
raises n=20); TJ 1 = trapezoidal, 2 = S-curve (the trapezoid averaged over max(AC, AG) / JK,
see rig_sim.motion), TJ while moving raises n=32; VA > VU raises n=10, AC/AG > AU n=11, and a VA,
AC, AG, JK, VU or AU below MIN_RATE_SETTING (1e-4 units/s^n, far below an encoder count a servo
tick) n=01 (PARAMETER OUT OF RANGE): never a motion of 1e300 s, nor an overflow; motion on an
unconfigured axis raises n=00; `ST` and `MO`/`MF` without axis act on all axes; a WT/WS wait
beyond MAX_WAIT_MS (a 32-bit count of ms) raises n=7, a PA/PR target or a DH value beyond MAX_POSITION
n=01.
"""

import collections
import math
import re
import threading
import time
from dataclasses import dataclass, field

from rig_sim.motion import AxisMotion, Piece, first_crossing, plan_move, plan_stop, plan_velocity

GENERAL_ERRORS = {
    0: "NO ERROR DETECTED",
    1: "PCI COMMUNICATION TIME-OUT",
    4: "EMERGENCY STOP ACTIVATED",
    6: "COMMAND DOES NOT EXIST",
    7: "PARAMETER OUT OF RANGE",
    8: "CABLE INTERLOCK ERROR",
    9: "AXIS NUMBER OUT OF RANGE",
    27: "COMMAND NOT ALLOWED",
    37: "AXIS NUMBER MISSING",
    38: "COMMAND PARAMETER MISSING",
}
AXIS_ERRORS = {
    0: "MOTOR TYPE NOT DEFINED",
    1: "PARAMETER OUT OF RANGE",
    2: "AMPLIFIER FAULT DETECTED",
    3: "FOLLOWING ERROR THRESHOLD EXCEEDED",
    4: "POSITIVE HARDWARE LIMIT DETECTED",
    5: "NEGATIVE HARDWARE LIMIT DETECTED",
    6: "POSITIVE SOFTWARE LIMIT DETECTED",
    7: "NEGATIVE SOFTWARE LIMIT DETECTED",
    8: "MOTOR / STAGE NOT CONNECTED",
    9: "FEEDBACK SIGNAL FAULT DETECTED",
    10: "MAXIMUM VELOCITY EXCEEDED",
    11: "MAXIMUM ACCELERATION EXCEEDED",
    13: "MOTOR NOT ENABLED",
    15: "MAXIMUM JERK EXCEEDED",
    20: "HOMING ABORTED",
    24: "SPEED OUT OF RANGE",
    30: "COMMAND NOT ALLOWED DURING HOMING",
    32: "INVALID TRAJECTORY MODE FOR MOVING",
}
SERVO_TICK_S = 0.0004  # TB? timestamps count 400 us servo ticks
# The smallest velocity, acceleration or jerk (units/s, /s^2, /s^3) a setting may have: the controller's
# trajectory runs in whole encoder counts per servo tick, so a rate far below one count per tick is out of range
# (PARAMETER OUT OF RANGE), never a motion that ends after 1e300 s.
MIN_RATE_SETTING = 1.0e-4
# The longest WT/WS wait (ms): the controller takes nn as a 32-bit count; a longer one is PARAMETER OUT OF RANGE
# (n=7), never a clock pushed to infinity (WS1e308 then made every error's timestamp raise an OverflowError).
MAX_WAIT_MS = 2**31 - 1
# The largest position a PA/PR target or a DH value may name (units): far beyond any stage's travel, far below
# where a motion's arithmetic overflows (DH1.3e155 then PA0 made a move of 1e155 deg: OverflowError).
MAX_POSITION = 1.0e9


def error_text(code):
    """The controller's text for an error code (axis codes are 100 * axis + n)."""
    if code >= 100:
        return f"AXIS-{code // 100} {AXIS_ERRORS[code % 100]}"
    return GENERAL_ERRORS[code]


@dataclass
class AxisConfig:
    """One controller axis: the stage on it and its power-up settings (units of the stage, deg here)."""

    configured: bool = True
    model: str = "URS150BPP"
    serial: str = "B000001"
    velocity: float = 10.0          # VA
    acceleration: float = 100.0     # AC
    deceleration: float = 100.0     # AG
    jerk: float = 1000.0            # JK
    max_velocity: float = 40.0      # VU
    max_acceleration: float = 160.0  # AU
    left_limit: float = -1.0e6      # SL (the URS150BPP turns without end)
    right_limit: float = 1.0e6      # SR
    units: int = 7                  # SN: 7 = degrees
    trajectory: int = 1             # TJ: 1 trapezoidal, 2 S-curve
    decimals: int = 4               # FP
    home_period: float = 360.0      # home switch every turn (at physical multiples); 0: one home at 0


def _default_axes():
    return [AxisConfig(serial="B145321"), AxisConfig(serial="B145322"),
            AxisConfig(configured=False, model="", serial="")]


@dataclass
class Esp301Config:
    """The emulated controller: axes and start-up state (the interpreter's), reply timing and faults (the server's)."""

    axes: list = field(default_factory=_default_axes)
    version: str = "ESP301 Version 1.1.1 16/01/14"
    reply_latency_s: float = 0.001
    slow_reply_probability: float = 0.0   # the real one stalls ~0.3% of replies ...
    slow_reply_s: float = 0.33            # ... for about 330 ms
    lost_reply_probability: float = 0.0   # a reply that never arrives (a bad cable), per reply
    garbled_reply_probability: float = 0.0  # a reply with corrupted characters, per reply
    stall_after_limit_s: float = 3.0
    home_search_s: float = 0.3            # OR: time spent finding the index once at the home switch
    motors_on: bool = False               # motor power at power-up
    tick_origin: int = 2141000000         # servo ticks at start: TB? timestamps wrap within an hour
    seed: int = 0


class CommandError(Exception):
    """A command the controller rejects: the code goes to the error FIFO, no reply is sent."""

    def __init__(self, code):
        super().__init__(error_text(code))
        self.code = code


_COMMAND = re.compile(r"^(\d*)([A-Z]{2})(.*)$")
_QUERY_WITHOUT_MARK = {"TP", "TV", "MD", "DP", "DV"}
_AXIS_COMMANDS = {"PA", "PR", "MV", "OR", "DH", "VA", "AC", "AG", "JK", "TJ", "VU", "AU", "SL",
                  "SR", "SN", "FP", "TP", "TV", "DP", "DV", "MD", "ID", "MO", "MF", "ST", "WS"}
_OPTIONAL_AXIS = {"ST", "MO", "MF", "WS"}
_NO_AXIS = {"AB", "TS", "TE", "TB", "VE", "WT"}
_PARAMETERS = {"VA": "velocity", "AC": "acceleration", "AG": "deceleration", "JK": "jerk",
               "VU": "max_velocity", "AU": "max_acceleration", "SL": "left_limit",
               "SR": "right_limit", "SN": "units", "TJ": "trajectory", "FP": "decimals"}


class _Axis:
    """Settings, motor state and trajectory of one axis."""

    def __init__(self, number, config):
        self.number = number
        self.config = config
        self.configured = config.configured
        self.settings = {name: getattr(config, name) for name in _PARAMETERS.values()}
        self.motor_on = False
        self.homing = False
        self.motion = AxisMotion(0.0)  # physical angle: the table starts at home
        self.origin = 0.0  # physical angle where the controller reads 0 (DH moves it, OR resets it)
        self.home_target = 0.0
        self.event = None  # (time, kind): "home", "limit+", "limit-"
        self.min_seen = self.max_seen = 0.0
        self._extremes_until = -math.inf

    def code(self, n):
        return 100 * self.number + n


class Controller:
    """The ESP301's command interpreter and motion state, without any I/O (esp301_server serves it)."""

    def __init__(self, config, clock=time.monotonic, wait=None):
        self.config = config
        self.clock = clock
        self._wait = wait or self._sleep_until
        self.start_time = clock()
        self.axes = [_Axis(i + 1, axis_config) for i, axis_config in enumerate(config.axes)]
        for axis in self.axes:
            axis.motor_on = config.motors_on and axis.configured
        self.fifo = collections.deque()
        self.last_limit_time = None
        self.lock = threading.RLock()
        self._commands = []  # (instant it took effect, command): what tests and benches check against

    @staticmethod
    def _sleep_until(t):
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    # -- errors -------------------------------------------------------------------
    def push_error(self, code, t=None):
        if len(self.fifo) < 10:
            self.fifo.append((code, self.ticks(self.clock() if t is None else t)))

    def ticks(self, t):
        count = self.config.tick_origin + int((t - self.start_time) / SERVO_TICK_S)
        return (count + 2 ** 31) % 2 ** 32 - 2 ** 31

    # -- time ---------------------------------------------------------------------
    def update(self, now=None):
        """Applies what happened up to now: limit hits (errors), homing completion."""
        now = self.clock() if now is None else now
        with self.lock:
            for axis in self.axes:
                if axis.event and axis.event[0] <= now:
                    t_event, kind = axis.event
                    axis.event = None
                    if kind == "home":
                        axis.homing = False
                        self._freeze(axis, t_event, axis.home_target)
                        axis.origin = axis.home_target
                    else:
                        axis.homing = False
                        self.push_error(axis.code(6 if kind == "limit+" else 7), t_event)
                        self.last_limit_time = t_event

    def _replan(self, axis, now, pieces, event=None):
        """Installs a new trajectory from now, cut at the first software-limit crossing."""
        self._fold_extremes(axis, now)
        axis.event = event
        left = axis.settings["left_limit"] + axis.origin
        right = axis.settings["right_limit"] + axis.origin
        for i, piece in enumerate(pieces):
            hits = [(t, level, kind) for t, level, kind in (
                (first_crossing(piece, right, True), right, "limit+"),
                (first_crossing(piece, left, False), left, "limit-")) if t is not None]
            if hits:
                t_hit, level, kind = min(hits)
                if not left <= piece.p0 <= right:  # already beyond (limits narrowed): stop where it is
                    level = piece.p0
                cut = Piece(piece.t0, t_hit, piece.p0, piece.v0, piece.a0)
                pieces = pieces[:i] + [cut, Piece(t_hit, math.inf, level, 0.0, 0.0)]
                axis.event = (t_hit, kind)
                break
        axis.motion.replace_from(now, pieces)

    def _fold_extremes(self, axis, now):
        lo, hi = axis.motion.extremes(axis._extremes_until, now)
        axis.min_seen, axis.max_seen = min(axis.min_seen, lo), max(axis.max_seen, hi)
        axis._extremes_until = now

    # -- observation (tests, the sensor unit) -----------------------------------------
    def extremes(self, number):
        """(min, max) physical angle an axis (1-based) ever reached, ramps and overshoots included."""
        with self.lock:
            axis = self.axes[number - 1]
            now = self.clock()
            lo, hi = axis.motion.extremes(axis._extremes_until, now)
            return min(axis.min_seen, lo), max(axis.max_seen, hi)

    @property
    def commands(self):
        """Every command so far, upper case, spaces removed, with the instant it took effect."""
        with self.lock:
            return list(self._commands)

    def errors(self):
        """The error FIFO [(code, text), ...] without popping it."""
        with self.lock:
            return [(code, error_text(code)) for code, _ in self.fifo]

    def axis_state(self, number, t=None):
        """(position, velocity, moving) of an axis (1-based) at t (default now), as TP/TV/MD read."""
        position, velocity, _ = self.axis_motion(number, t)
        with self.lock:
            axis = self.axes[number - 1]
            now = self.clock() if t is None else t
            if isinstance(now, (int, float)):
                moving = self.moving(axis, now)
            else:
                moving = ((now < axis.motion.end_time())
                          | (axis.homing and axis.event is not None and now < axis.event[0]))
        return position, velocity, moving

    def axis_motion(self, number, t=None, physical=False):
        """(position, velocity, acceleration) of an axis at t (a float or an array of times).

        Positions are the controller's (as TP reads) or, with physical, the stage's angle from
        its home (they differ only after DH); the sensor unit uses the physical angle.
        """
        with self.lock:
            axis = self.axes[number - 1]
            offset = 0.0 if physical else axis.origin
            if t is None or isinstance(t, (int, float)):
                p, v, acc = axis.motion.state(self.clock() if t is None else float(t))
                return p - offset, v, acc
            p, v, acc = axis.motion.states(t)
            return p - offset, v, acc

    def moving(self, axis, t):
        homing = axis.homing and axis.event is not None and t < axis.event[0]
        return homing or t < axis.motion.end_time()

    def _freeze(self, axis, now, position=None):
        self._fold_extremes(axis, now)
        axis.motion.freeze(now, position)
        if position is not None:
            axis.min_seen, axis.max_seen = min(axis.min_seen, position), max(axis.max_seen, position)

    # -- the line interpreter -----------------------------------------------------
    def handle(self, line):
        """Runs one received line (without its CR); returns the replies of its queries, in order."""
        replies = []
        self.execute(line, replies.append)
        return replies

    def execute(self, line, reply):
        """Runs one received line; reply(text) is called once per answered query."""
        for raw in line.replace(" ", "").replace("\t", "").upper().split(";"):
            if not raw:
                continue
            with self.lock:
                now = self.clock()
                self.update(now)
                self._commands.append((now, raw))
                try:
                    text = self._command(raw, now)
                except CommandError as error:
                    self.push_error(error.code)
                    continue
            if isinstance(text, tuple):  # ("wait", time): blocks every later command of the line
                self._wait(text[1])
            elif text is not None:
                reply(text)

    def _axes_for(self, number, mnemonic):
        if number is None:
            if mnemonic in _OPTIONAL_AXIS:
                return self.axes
            raise CommandError(37)
        if number == 0:
            return self.axes
        if number > len(self.axes):
            raise CommandError(9)
        return [self.axes[number - 1]]

    def _command(self, raw, now):
        match = _COMMAND.match(raw)
        if not match:
            raise CommandError(6)
        digits, mnemonic, rest = match.groups()
        number = int(digits) if digits else None
        query = rest == "?"
        if mnemonic in _QUERY_WITHOUT_MARK and rest == "":
            query = True
        if rest.endswith("?") and not query:
            raise CommandError(6)
        if mnemonic in _NO_AXIS:
            if digits and mnemonic != "AB":
                raise CommandError(9 if number else 6)
            return self._general(mnemonic, rest, query, now)
        if mnemonic not in _AXIS_COMMANDS:
            raise CommandError(6)
        axes = self._axes_for(number, mnemonic)
        params = rest.split(",") if rest and not query else []
        if query:
            return self._query(mnemonic, axes, now)
        replies = [self._setter(mnemonic, axis, params, now, all_axes=len(axes) > 1) for axis in axes]
        waits = [r for r in replies if isinstance(r, tuple)]
        return max(waits) if waits else None

    def _general(self, mnemonic, rest, query, now):
        if mnemonic == "AB":
            if rest:
                raise CommandError(6)
            for axis in self.axes:
                self._freeze(axis, now)
                axis.event, axis.homing = None, False
            return None
        if mnemonic == "TS":
            bits = 0
            for axis in self.axes[:3]:
                if self.moving(axis, now):
                    bits |= 1 << (axis.number - 1)
            if any(axis.motor_on for axis in self.axes):
                bits |= 0x10
            return chr(0x40 | bits)
        if mnemonic in ("TE", "TB", "VE"):
            if not query:
                raise CommandError(6)
            if mnemonic == "VE":
                return self.config.version
            code, ticks = self.fifo.popleft() if self.fifo else (0, self.ticks(now))
            return str(code) if mnemonic == "TE" else f"{code}, {ticks}, {error_text(code)}"
        # WT: wait nn ms
        if query:
            raise CommandError(6)
        if not rest:
            raise CommandError(38)
        return ("wait", now + _wait_ms(rest) / 1000.0)

    def _query(self, mnemonic, axes, now):
        values = [self._query_axis(mnemonic, axis, now) for axis in axes]
        return ", ".join(values)

    def _query_axis(self, mnemonic, axis, now):
        if mnemonic in ("PA", "PR", "MV", "OR", "DH", "ST", "WS", "MF"):
            raise CommandError(6)
        if mnemonic == "ID":
            return f"{axis.config.model or 'UNKNOWN'}, SN{axis.config.serial or '000000'}"
        if mnemonic == "MO":
            return "1" if axis.motor_on else "0"
        if mnemonic == "MD":
            return "0" if self.moving(axis, now) else "1"
        if not axis.configured and mnemonic in ("TP", "TV", "DP", "DV"):
            return "0.000"
        decimals = int(axis.settings["decimals"])
        if mnemonic in ("TP", "TV"):
            position, velocity, _ = axis.motion.state(now)
            return f"{position - axis.origin if mnemonic == 'TP' else velocity:.{decimals}f}"
        if mnemonic in ("DP", "DV"):
            position, velocity, _ = axis.motion.base_state(now)
            return f"{position - axis.origin if mnemonic == 'DP' else velocity:.{decimals}f}"
        value = axis.settings[_PARAMETERS[mnemonic]]
        if mnemonic in ("SN", "TJ", "FP"):
            return str(int(value))
        return f"{value:.4f}"

    def _setter(self, mnemonic, axis, params, now, all_axes):
        if mnemonic in ("TP", "TV", "DP", "DV", "MD", "ID"):
            raise CommandError(6)
        if mnemonic in ("MO", "MF"):
            if not self._plain_command_applies(axis, params, all_axes):
                return None
            if mnemonic == "MF" and axis.motor_on:
                self._freeze(axis, now)
                axis.event, axis.homing = None, False
            axis.motor_on = mnemonic == "MO"
            return None
        if mnemonic == "ST":
            if not self._plain_command_applies(axis, params, all_axes):
                return None
            if axis.homing:
                axis.homing = False
                self.push_error(axis.code(20))
            p, v, _ = axis.motion.base_state(now)
            self._replan(axis, now, plan_stop(now, p, v, axis.settings["deceleration"]))
            return None
        if mnemonic == "WS":
            delay = _wait_ms(params[0]) / 1000.0 if params and params[0] else 0.0
            end = axis.motion.end_time() if axis.configured else now
            if axis.homing:
                end = max(end, axis.event[0])
            return ("wait", max(end, now) + delay)
        if not params or params[0] == "":
            raise CommandError(38)
        if mnemonic in _PARAMETERS:
            return self._set_parameter(mnemonic, axis, params[0], now)
        # motion: PA PR MV OR DH
        if not axis.configured:
            raise CommandError(axis.code(0))
        if mnemonic == "DH":
            value = _number(params[0])
            if abs(value) > MAX_POSITION:
                raise CommandError(axis.code(1))
            if self.moving(axis, now):
                raise CommandError(27)
            axis.origin = axis.motion.state(now)[0] - value
            return None
        value = _number(params[0]) if mnemonic in ("PA", "PR") else None
        if not axis.motor_on:
            raise CommandError(axis.code(13))
        if axis.homing:
            raise CommandError(axis.code(30))
        s = axis.settings
        p, v, _ = axis.motion.base_state(now)
        if mnemonic == "MV":
            if params[0] not in ("+", "-"):
                raise CommandError(axis.code(1))
            target_v = s["velocity"] if params[0] == "+" else -s["velocity"]
            self._start_smoothing(axis, now)
            self._replan(axis, now, plan_velocity(now, p, v, target_v, s["acceleration"], s["deceleration"]))
            return None
        if mnemonic == "OR":
            mode = int(_number(params[0]))
            if not 0 <= mode <= 6:
                raise CommandError(axis.code(1))
            self._start_smoothing(axis, now)
            period = axis.config.home_period
            axis.home_target = period * round(p / period) if period > 0 else 0.0  # the nearest home switch
            pieces = plan_move(now, p, v, axis.home_target, s["velocity"], s["acceleration"], s["deceleration"])
            self._replan(axis, now, pieces)
            axis.homing = True
            axis.event = (max(axis.motion.end_time(), now) + self.config.home_search_s, "home")
            return None
        target = value + axis.origin if mnemonic == "PA" else axis.motion.target() + value
        if abs(value) > MAX_POSITION or abs(target - axis.origin) > MAX_POSITION:
            raise CommandError(axis.code(1))
        if target > s["right_limit"] + axis.origin:
            raise CommandError(axis.code(6))
        if target < s["left_limit"] + axis.origin:
            raise CommandError(axis.code(7))
        self._start_smoothing(axis, now)
        self._replan(axis, now, plan_move(now, p, v, target, s["velocity"], s["acceleration"],
                                          s["deceleration"]))
        return None

    @staticmethod
    def _plain_command_applies(axis, params, all_axes):
        """Checks MO/MF/ST (no parameters); False: an unconfigured axis an all-axes command skips."""
        if params:
            raise CommandError(6)
        if not axis.configured:
            if all_axes:
                return False
            raise CommandError(axis.code(0))
        return True

    def _start_smoothing(self, axis, now):
        """S-curve window for a move starting now; kept unchanged while the axis moves."""
        if self.moving(axis, now):
            return
        s = axis.settings
        self._freeze(axis, now)
        axis.motion.smoothing = (max(s["acceleration"], s["deceleration"]) / s["jerk"]
                                 if int(s["trajectory"]) == 2 else 0.0)

    def _set_parameter(self, mnemonic, axis, text, now):
        value = _number(text)
        s = axis.settings
        if mnemonic in ("VA", "AC", "AG", "VU", "AU", "JK") and value < MIN_RATE_SETTING:
            raise CommandError(axis.code(1))
        if mnemonic == "VA":
            if value > s["max_velocity"]:
                raise CommandError(axis.code(10))
        elif mnemonic in ("AC", "AG"):
            if value > s["max_acceleration"]:
                raise CommandError(axis.code(11))
        elif mnemonic == "TJ":
            if value not in (1, 2):
                raise CommandError(axis.code(1))
            if self.moving(axis, now):
                raise CommandError(axis.code(32))
        elif mnemonic == "SN":
            if value not in range(0, 11):
                raise CommandError(axis.code(1))
        elif mnemonic == "FP":
            if value not in range(0, 8):
                raise CommandError(axis.code(1))
        s[_PARAMETERS[mnemonic]] = value
        return None


def _wait_ms(text):
    value = _number(text, nonnegative=True)
    if value > MAX_WAIT_MS:
        raise CommandError(7)
    return value


def _number(text, nonnegative=False):
    try:
        value = float(text)
    except ValueError:
        raise CommandError(7) from None
    if not math.isfinite(value) or (nonnegative and value < 0):
        raise CommandError(7)
    return value
