"""The sensor unit's serial port read in a thread of its own, reopened with back-off when it fails."""

import os
import select
import threading
import time

import serial

OPENING, OPEN, LOST, CLOSED = "opening", "open", "lost", "closed"
# s between looks for a port that does not exist (yet): a device plugged in, a simulator's pty created.
APPEAR_CHECK_S = 0.02


class SerialLink:
    """Reads a serial port and hands every read to on_data(bytes, receive_time); never raises out.

    on_open() runs after each successful open (the stream starts anew), on_idle(time) when the line
    stayed silent for idle_s, or for confirm_s when the previous callback returned True (it waits
    to know whether silence follows). A port that fails to open or to read is closed and reopened after
    a back-off that doubles from min_backoff_s to max_backoff_s; a port that does not exist is opened
    as soon as it appears instead (looked for every APPEAR_CHECK_S). state, last_error and reconnects
    say what happened.

    priority 1-99 runs the reading thread under SCHED_FIFO at that priority (Linux; needs CAP_SYS_NICE
    or an RLIMIT_RTPRIO that allows it): the thread that reads and publishes every frame is then not
    made to wait behind the machine's other processes. Refused, it reads at normal priority and
    `scheduling` says why; 0 (the default) leaves the scheduling alone.
    """

    def __init__(self, port, baud, on_data, on_open=None, on_idle=None, min_backoff_s=0.2,
                 max_backoff_s=5.0, idle_s=0.05, confirm_s=0.002, clock=time.time, log=None, priority=0):
        self.port = port
        self.baud = baud
        self._on_data = on_data
        self._on_open = on_open or (lambda: None)
        self._on_idle = on_idle or (lambda t: None)
        self.min_backoff_s = min_backoff_s
        self.max_backoff_s = max_backoff_s
        self.idle_s = idle_s
        self.confirm_s = confirm_s
        self._clock = clock
        self._log = log or (lambda level, text: None)
        self.state = OPENING
        self.last_error = ""
        self.opens = 0
        self.bytes_read = 0
        self.priority = priority
        self.scheduling = "normal"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"serial {port}", daemon=True)

    @property
    def reconnects(self):
        """Times the port was opened again after the first time."""
        return max(0, self.opens - 1)

    def start(self):
        self._thread.start()
        return self

    def stop(self, timeout=2.0):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)
        self.state = CLOSED

    def _set_priority(self):
        if not self.priority:
            return
        try:
            # pid 0: the calling thread only (Linux schedules threads), not the node's other threads.
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
        except (OSError, AttributeError) as exc:
            self.scheduling = f"normal (SCHED_FIFO {self.priority} refused: {exc})"
            self._log("warn", f"reading {self.port} at normal priority: SCHED_FIFO {self.priority} refused: {exc}")
            return
        self.scheduling = f"SCHED_FIFO {self.priority}"

    def _run(self):
        self._set_priority()
        while not self._stop.is_set():
            try:
                self._serve()
            except Exception as exc:  # noqa: BLE001 - a bug in a callback must not end the reading
                self._lost(f"{self.port}: unexpected {exc!r}")
                self._stop.wait(self.max_backoff_s)

    def _serve(self):
        backoff = self.min_backoff_s
        while not self._stop.is_set():
            try:
                port = serial.Serial(self.port, self.baud, timeout=self.idle_s)
            except (serial.SerialException, OSError, ValueError) as exc:
                self._lost(f"cannot open {self.port}: {exc}")
                if not os.path.exists(self.port):
                    # Nothing to back off from: the port opens the moment it is there.
                    while not os.path.exists(self.port) and not self._stop.wait(APPEAR_CHECK_S):
                        pass
                    continue
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self.max_backoff_s)
                continue
            self.opens += 1
            self.state = OPEN
            self.last_error = ""
            backoff = self.min_backoff_s
            self._log("info", f"{self.port} open at {self.baud} baud")
            try:
                self._on_open()
                self._read(port)
            except (serial.SerialException, OSError, TypeError) as exc:
                # TypeError: pyserial's read of a port closed under it
                self._lost(f"{self.port} failed: {exc}")
                self._stop.wait(self.min_backoff_s)
            finally:
                try:
                    port.close()
                except (serial.SerialException, OSError):
                    pass

    def _read(self, port):
        fd = port.fileno()
        quick = False  # the decoder waits to see whether the line stays silent after a frame
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], self.confirm_s if quick else self.idle_s)
            if not ready:
                quick = bool(self._on_idle(self._clock()))
                continue
            data = port.read(port.in_waiting or 1)  # readable with nothing waiting: pyserial raises (unplugged)
            now = self._clock()
            if data:
                self.bytes_read += len(data)
                quick = bool(self._on_data(data, now))

    def _lost(self, text):
        if self.state != LOST or text != self.last_error:
            self._log("warn", text)
        self.state = LOST
        self.last_error = text
