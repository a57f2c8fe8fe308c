"""The console's live model of the rig (table, sensor link, diagnostics, run), fed by the node, read by the server."""

import collections
import math
import threading
import time

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
# imu_bridge's counters the page shows beside the plots (its /diagnostics values).
BRIDGE_COUNTERS = ("frame_rate_hz", "frames", "lost_frames", "rejected_frames", "crc_failures", "resyncs",
                   "skipped_bytes", "counter_resets")


def _number(value):
    """A JSON-safe float: NaN and infinities become None (JSON has neither)."""
    value = float(value)
    return value if math.isfinite(value) else None


class SampleBuffer:
    """Frames of the shown fields between two pushes, thinned to at most `max_points` per push.

    The node appends every frame (1,000/s and more); the pushes to the browsers (20/s) take a strided
    subset, so a page draws a bounded number of points whatever the frame rate.
    """

    def __init__(self, names, max_points=10):
        self.names = list(names)
        self.max_points = max_points
        self._times, self._rows = [], []

    def append(self, t, row):
        self._times.append(t)
        self._rows.append(row)

    def drain(self):
        """{t: [...], name: [...]} of the thinned frames since the last drain; empties the buffer."""
        times, rows = self._times, self._rows
        self._times, self._rows = [], []
        stride = max(1, math.ceil(len(times) / self.max_points))
        picked = range(len(times) - 1, -1, -stride)[::-1]  # keep the newest frame
        out = {"t": [round(times[i], 4) for i in picked]}
        for column, name in enumerate(self.names):
            out[name] = [_number(rows[i][column]) for i in picked]
        return out


class ConsoleState:
    """Everything the page shows, updated from ROS callbacks and read as JSON by the server (one lock)."""

    def __init__(self, shown_fields=(), temperature_fields=(), clock=time.monotonic, rig="/"):
        self._lock = threading.Lock()
        self.rig = rig                 # the namespace of the rig this is the state of
        self._clock = clock
        self.shown = list(shown_fields)
        self.temperatures = list(temperature_fields)
        self.samples = SampleBuffer(self.shown + self.temperatures)
        self._columns = None           # field name -> index in the RawFrame, set on the first frame
        self._frame_names = None
        self.table = None
        self.homed = None
        self.cable_wrap = None
        self.diagnostics = {}
        self.frames = 0
        self.lost_frames = 0
        self._rate_window = collections.deque()   # receive times of the last second of frames
        self._first_frame = None       # receive time of the first frame this state took
        self.run = None
        self.last_goal = None
        self.limits = None
        self.t0 = clock()

    # ---- from the node ------------------------------------------------------------------------

    def on_table(self, msg):
        table = {
            "connected": bool(msg.connected),
            "inner": {"position": _number(msg.inner_position), "rate": _number(msg.inner_velocity),
                      "moving": bool(msg.inner_moving)},
            "outer": {"position": _number(msg.outer_position), "rate": _number(msg.outer_velocity),
                      "moving": bool(msg.outer_moving)},
            "moving": bool(msg.inner_moving or msg.outer_moving),
            "motors_on": bool(msg.motors_on),
            "outer_wrap": _number(msg.outer_wrap),
            "active_goal": msg.active_goal,
            "error_code": int(msg.last_error_code), "error_text": msg.last_error_text,
        }
        with self._lock:
            self.table = table

    def on_frame(self, names, values, lost_frames):
        now = self._clock()
        with self._lock:
            # The field order is the layout's: looked up once, again only if the frame's width changes.
            if self._frame_names is None or len(names) != len(self._frame_names):
                self._frame_names = list(names)
                index = {n: i for i, n in enumerate(names)}
                self._columns = [index.get(n) for n in self.samples.names]
            row = [values[i] if i is not None else math.nan for i in self._columns]
            self.samples.append(now - self.t0, row)
            self.frames += 1
            if self._first_frame is None:
                self._first_frame = now
            self.lost_frames = int(lost_frames)
            window = self._rate_window
            window.append(now)
            while window[0] < now - 1.0:
                window.popleft()

    def on_diagnostics(self, statuses):
        """statuses: (name, level, message, {key: value}) of one /diagnostics message."""
        now = self._clock()
        with self._lock:
            for name, level, message, values in statuses:
                node = name.split(":", 1)[0].strip() or name
                self.diagnostics[name] = {"node": node, "name": name, "level": LEVELS.get(int(level), str(level)),
                                          "message": message, "values": dict(values), "received": now}
                if node == "rotary_table":
                    if "homed" in values:
                        self.homed = values["homed"] == "True"
                    if "cable_wrap" in values:
                        try:
                            self.cable_wrap = float(values["cable_wrap"])
                        except ValueError:
                            pass

    def restart_frames(self):
        """The rig shown again after its frames paused: its rate measured afresh, no samples from before."""
        with self._lock:
            self._rate_window.clear()
            self._first_frame = None
            self.samples.drain()

    def set_limits(self, limits):
        with self._lock:
            self.limits = limits
            if self.cable_wrap is None:
                self.cable_wrap = limits.cable_wrap

    def set_run(self, run):
        with self._lock:
            self.run = run

    def update_run(self, **changes):
        with self._lock:
            if self.run is not None:
                self.run.update(changes)

    def set_last_goal(self, goal):
        with self._lock:
            self.last_goal = goal

    # ---- for the server -----------------------------------------------------------------------

    def table_snapshot(self):
        with self._lock:
            return dict(self.table) if self.table else None

    def _frame_rate(self, now):
        """Frames per second over the last second; over less while this state has not yet seen a whole second.

        A state taken on a rig a moment ago (the console switched to it) counts its first frames over the time
        since they began, not over a second it did not watch; until a quarter second is in, 0 (not measured).
        """
        window = self._rate_window
        recent = sum(1 for t in window if t >= now - 1.0)
        if self._first_frame is None or now - self._first_frame >= 1.0 or not recent:
            return float(recent)
        span = window[-1] - window[0]
        return round((len(window) - 1) / span, 3) if span >= 0.25 else 0.0

    def snapshot(self):
        """The whole state as plain JSON data (GET /api/state and every push)."""
        now = self._clock()
        with self._lock:
            table = None
            if self.table is not None:
                table = dict(self.table, homed=self.homed)
                wrap = self.table["outer_wrap"]
                table["cable_wrap"] = self.cable_wrap
                table["wrap_left"] = (None if self.cable_wrap is None or wrap is None
                                      else round(self.cable_wrap - abs(wrap), 3))
            bridge = next((d["values"] for d in self.diagnostics.values() if d["node"] == "imu_bridge"), {})
            link = {"frames": self.frames, "frame_rate_hz": self._frame_rate(now), "lost_frames": self.lost_frames,
                    "bridge": {k: bridge[k] for k in BRIDGE_COUNTERS if k in bridge}}
            diagnostics = [{k: v for k, v in d.items() if k != "received"} | {"age_s": round(now - d["received"], 1)}
                           for d in sorted(self.diagnostics.values(), key=lambda d: d["name"])]
            limits = None
            if self.limits is not None:
                lim = self.limits
                limits = {"inner_min": lim.inner_min, "inner_max": lim.inner_max, "outer_min": lim.outer_min,
                          "outer_max": lim.outer_max, "max_speed": lim.max_speed, "min_speed": lim.min_speed,
                          "cable_wrap": lim.cable_wrap, "travel_speed": lim.travel_speed}
            return {"rig": {"name": self.rig.strip("/"), "namespace": self.rig},
                    "table": table, "link": link, "diagnostics": diagnostics,
                    "run": dict(self.run) if self.run else None, "last_goal": self.last_goal, "limits": limits,
                    "fields": {"shown": self.shown, "temperatures": self.temperatures}}

    def drain_samples(self):
        with self._lock:
            return self.samples.drain()
