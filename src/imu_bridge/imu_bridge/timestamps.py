"""Frame time stamps from the receive time smoothed by the sample counter: no buffering jitter, no drift."""

import math
from collections import deque


class SampleClock:
    """Maps a frame's sample counter to a time on the host clock.

    The sample period, as the host clock measures it, comes from a least-squares line through every
    frame's (counter, receive time), forgetting with time constant `window_s`, so the unit's crystal
    drift is followed over hours. Serial buffering only ever delays a frame, so the line is placed at
    the earliest-arriving frames: one per `block_s`, the lowest over `window_s`. Changes of the line
    are slewed over one block so that stamps stay smooth; stamps always increase and are not later
    than the receive time (but by microseconds at start-up, to keep them increasing).

    A host that falls behind (a starved reader, a sender that cannot keep up) delivers frames late, each later
    than the one before, for seconds: no clock can tell that from a faster crystal but by its size. Once
    `settle_s` of frames have set the line, a frame more than `late_s` above it is stamped from the line and
    not learned from (a crystal is off by parts per million, not by a quarter of a second), so the period and
    the line do not follow the delay; a delay that persists for longer than `window_s` (the lowest block
    has left the window) moves the line up to it.
    """

    def __init__(self, rate_hz, block_s=1.0, window_s=120.0, settle_s=10.0, late_s=0.25):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz {rate_hz} must be > 0")
        self.nominal_period = 1.0 / rate_hz
        self.block_s = float(block_s)
        self.window_s = float(window_s)
        self.settle_s = float(settle_s)
        self.late_s = float(late_s)
        self.resets = 0
        self.late_arrivals = 0  # frames stamped from the line and not learned from
        self.reset()

    def reset(self):
        """Forgets everything (the unit restarted its counter)."""
        self._base = None  # (counter, time) all others are relative to, for float precision
        self._period = self.nominal_period
        self._line = (0, 0.0, self._period)  # (c0, t0, slope): stamp = t0 + slope * (c - c0)
        self._sums = [0.0] * 5  # forgetting sums of w, c, t, c*c, c*t, with c and t relative to _ref
        self._ref = (0, 0.0)
        self._last = None  # (c, t) of the previous frame
        self._blocks = deque()  # lower-envelope points (c, t), one per block
        self._block_start = 0.0
        self._best = None  # (offset, c, t) of the earliest frame of the current block
        self._span = 0.0  # seconds of frames in the sums
        self._previous = -math.inf  # the last stamp handed out

    @property
    def period(self):
        """The sample period as currently estimated, in host seconds."""
        return self._period

    def stamp(self, counter, receive_time):
        """The smoothed time of the frame with this counter that arrived at receive_time (seconds)."""
        if self._last is not None and counter - self._base[0] <= self._last[0]:
            self.reset()
            self.resets += 1
        if self._base is None:
            self._base = (counter, receive_time)
        c = counter - self._base[0]
        t = receive_time - self._base[1]
        c0, t0, slope = self._line
        late = self._span >= self.settle_s and t - (t0 + slope * (c - c0)) > self.late_s
        self.late_arrivals += late
        self._learn(c, t, late)
        c0, t0, slope = self._line
        s = t0 + slope * (c - c0)
        if s > t:
            # Arrived sooner than the line says: the envelope is lower; move the line down to it.
            self._line = (c, t, slope)
            s = t
        if s <= self._previous:
            # Time never stands still or runs backwards, not even at start-up, when the line still moves
            # (a microsecond on: frames of one read all arrived at the same receive time).
            s = self._previous + 1e-6
        self._previous = s
        return self._base[1] + s

    def _learn(self, c, t, late=False):
        sums = self._sums
        if self._last is not None:
            dt = max(0.0, t - self._last[1])
            forget = math.exp(-dt / self.window_s)
            for i in range(5):
                sums[i] *= forget
            self._span += dt
        self._last = (c, t)
        if not late:
            x, y = c - self._ref[0], t - self._ref[1]
            sums[0] += 1.0
            sums[1] += x
            sums[2] += y
            sums[3] += x * x
            sums[4] += x * y
        offset = t - self._period * c
        if self._best is None or offset < self._best[0]:
            self._best = (offset, c, t)
        if t - self._block_start >= self.block_s:
            self._blocks.append(self._best[1:])
            self._best = None
            self._block_start = t
            while len(self._blocks) > 1 and self._blocks[-1][1] - self._blocks[0][1] > self.window_s:
                self._blocks.popleft()
            self._refit(c)

    def _recentre(self, c, t):
        """Moves the sums' origin to (c, t) so that their differences keep full precision."""
        w, sc, st, scc, sct = self._sums
        dc, dt = c - self._ref[0], t - self._ref[1]
        self._sums = [w, sc - dc * w, st - dt * w, scc - 2 * dc * sc + dc * dc * w,
                      sct - dc * st - dt * sc + dc * dt * w]
        self._ref = (c, t)

    def _refit(self, c_now):
        self._recentre(*self._last)
        w, sc, st, scc, sct = self._sums
        var = scc / w - (sc / w) ** 2
        old_period = self._period
        if self._span >= 0.5 * self.block_s and var > 0:
            slope = (sct / w - (sc / w) * (st / w)) / var
            if slope > 0:
                self._period = slope
        slope = self._period
        # The target line: the estimated period, through the lowest of the blocks' earliest frames.
        intercept = min(p[1] - slope * p[0] for p in self._blocks)
        c0, t0, old_slope = self._line
        now = t0 + old_slope * (c_now - c0)
        span = max(1.0, self.block_s / slope)  # frames in one block
        slewed = (intercept + slope * (c_now + span) - now) / span
        far = abs(intercept + slope * c_now - now) > 10 * slope or abs(slope - old_period) > 1e-3 * slope
        if far or slewed <= 0:
            self._line = (c_now, intercept + slope * c_now, slope)  # too far off to slew (start-up)
        else:
            self._line = (c_now, now, slewed)
