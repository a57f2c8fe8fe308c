"""The ESP301 interpreter (rig_sim.esp301) served on a pseudo-terminal by a thread, with link faults.

API (stable; the rotary_table tests code against it)::

    emu = Esp301Emulator(config=Esp301Config(), link_path=None)
    path = emu.start()        # the pty slave path, or link_path (a symlink to it)
    serial.Serial(path, 19200, rtscts=True, timeout=0.5)   # what a client does
    emu.path                  # same as start()'s return value
    emu.set_fault(mode)       # None | "no_reply" | "garbled" | "stall_after_limit" | "vanish"
    emu.restore()             # clears the fault; after "vanish" the port comes back at the same link
    emu.commands              # copy of [(time.monotonic(), "1PA10"), ...]: every command, upper case,
                              # spaces removed, with the instant it took effect
    emu.axis_state(axis, t=None) -> (position, velocity, moving)   # as TP/TV/MD read; t on the
                              # time.monotonic() clock, a float or an array (then arrays come back)
    emu.axis_motion(axis, t, physical=False) -> (position, velocity, acceleration)
    emu.axis_extremes(axis)   -> (min, max) physical angle the axis ever reached (ramps included)
    emu.controller            # the interpreter (rig_sim.esp301.Controller): config, axes, fifo, ...
    emu.errors()              # copy of the error FIFO [(code, text), ...] without popping it
    emu.stop()                # also: with Esp301Emulator(...) as emu; emu.error after a crash

Replies leave `reply_latency_s` after their query (plus `slow_reply_s` with
`slow_reply_probability`); with `lost_reply_probability` a reply is dropped and with
`garbled_reply_probability` garbled, each at random (a bad cable, for the soak). Fault modes: "no_reply" executes commands but sends nothing;
"garbled" corrupts the characters of every reply (still CR LF terminated); "stall_after_limit"
stops reading for `stall_after_limit_s` after each limit hit; "vanish" closes the pty (the port
and the link disappear) until restore().
"""

import os
import random
import select
import threading
import time

from rig_sim.esp301 import Controller, Esp301Config
from rig_sim.pty_link import PtyEmulator

FAULT_MODES = (None, "no_reply", "garbled", "stall_after_limit", "vanish")


class Esp301Emulator(PtyEmulator):
    """The controller on a pseudo-terminal, served by a thread (see the module docstring for the API)."""

    thread_name = "esp301-emulator"

    def __init__(self, config=None, link_path=None):
        super().__init__(link_path)
        self.config = config or Esp301Config()
        self.controller = Controller(self.config, clock=time.monotonic, wait=self._wait_until)
        self._fault = None
        self._random = random.Random(self.config.seed)
        self._close_request = threading.Event()
        self._closed = threading.Event()

    def start(self):
        """Opens the pty, starts serving it, and returns the path clients open."""
        if self._fault == "vanish":  # a new start brings a vanished port back
            self.restore()
        return super().start()

    # -- faults ---------------------------------------------------------------------
    def set_fault(self, mode):
        """Selects a fault mode (None clears it; "vanish" closes the port before returning)."""
        if mode not in FAULT_MODES:
            raise ValueError(f"fault mode {mode!r}: allowed {FAULT_MODES}")
        previous, self._fault = self._fault, mode
        if mode == "vanish" and previous != "vanish":
            if self._thread is None:
                self._close_pty()
            else:  # the serving thread closes it, so it never touches a reused descriptor
                self._closed.clear()
                self._close_request.set()
                self._closed.wait(5.0)
        elif previous == "vanish" and mode != "vanish":
            self._open_pty()

    def restore(self):
        """Clears any fault; a vanished port comes back (same link path)."""
        self.set_fault(None)

    @property
    def fault(self):
        return self._fault

    # -- observation for tests and the sensor unit: the interpreter's -------------------
    @property
    def commands(self):
        return self.controller.commands

    def errors(self):
        return self.controller.errors()

    def axis_state(self, axis, t=None):
        """(position, velocity, moving) of a controller axis (1-based) at monotonic time t, as TP/TV read."""
        return self.controller.axis_state(axis, t)

    def axis_motion(self, axis, t=None, physical=False):
        """(position, velocity, acceleration) of an axis at t (see Controller.axis_motion)."""
        return self.controller.axis_motion(axis, t, physical)

    def axis_extremes(self, axis):
        """(min, max) physical angle the axis ever reached, ramps and overshoots included."""
        return self.controller.extremes(axis)

    # -- serving --------------------------------------------------------------------
    def _wait_until(self, t):
        while self._running.is_set() and not self._close_request.is_set():
            delay = t - time.monotonic()
            if delay <= 0:
                return
            time.sleep(min(delay, 0.02))

    def _serve(self):
        buffer = b""
        while self._running.is_set():
            if self._close_request.is_set():
                self._close_request.clear()
                self._close_pty()
                self._closed.set()
            master = self._master
            if master is None:  # vanished
                buffer = b""
                time.sleep(0.02)
                continue
            try:
                ready, _, _ = select.select([master], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(master, 4096)
            except (OSError, ValueError):
                continue  # closed under us (vanish) or no client: carry on
            buffer += data
            while b"\r" in buffer and self._running.is_set():
                line, buffer = buffer.split(b"\r", 1)
                self._handle(line.replace(b"\n", b"").decode("ascii", errors="replace"))

    def _handle(self, line):
        now = time.monotonic()
        ctl = self.controller
        ctl.update(now)
        if self._fault == "stall_after_limit" and ctl.last_limit_time is not None:
            self._wait_until(ctl.last_limit_time + self.config.stall_after_limit_s)
        ctl.execute(line, self._reply)

    def _reply(self, text):
        if self._fault in ("no_reply", "vanish"):
            return
        delay = self.config.reply_latency_s
        if self.config.slow_reply_probability and self._random.random() < self.config.slow_reply_probability:
            delay += self.config.slow_reply_s
        if delay > 0:
            self._wait_until(time.monotonic() + delay)
        if self.config.lost_reply_probability and self._random.random() < self.config.lost_reply_probability:
            return
        if self._fault == "garbled" or (self.config.garbled_reply_probability
                                        and self._random.random() < self.config.garbled_reply_probability):
            text = self._garble(text)
        master = self._master
        if master is None:
            return
        try:
            os.write(master, text.encode("ascii", errors="replace") + b"\r\n")
        except (BlockingIOError, OSError):
            pass  # nobody reads, or the port vanished: the reply is lost like on a real line

    def _garble(self, text):
        junk = "#?@~%&*^!|x\x7f"
        chars = [self._random.choice(junk) if self._random.random() < 0.5 else ch for ch in text]
        if chars == list(text):
            chars[0] = "#"
        return "".join(chars)
