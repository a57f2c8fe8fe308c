"""A table turned by hand through random orientations: the motion source of a simulated table-free calibration.

`TumbledTable(poses, hold_s, peak_rate_deg_s, rest_s)` stands at poses[0] for rest_s, then for each next pose
moves both axes with a cosine profile (the inner axis the short way round), no faster than peak_rate_deg_s
(within the gyros' range, as a hand would), and holds it for hold_s. It answers `axis_motion(axis, t)` like
the ESP301 emulator and rig_sim.sensor_unit.StaticTable (deg, deg/s, deg/s^2).
"""

import numpy as np


def random_poses(count, seed=0):
    """count (inner, outer) angle pairs in deg, gravity directions spread over the sphere (uniform in cos)."""
    rng = np.random.default_rng([int(seed), 36])
    outer = np.degrees(np.arccos(rng.uniform(-1.0, 1.0, count))) * rng.choice([-1.0, 1.0], count)
    inner = rng.uniform(-180.0, 180.0, count)
    return [(float(a), float(b)) for a, b in zip(inner, outer)]


class TumbledTable:
    def __init__(self, poses, hold_s=4.0, peak_rate_deg_s=40.0, rest_s=15.0, min_move_s=1.5):
        poses = np.asarray(poses, dtype=float).copy()
        for k in range(1, len(poses)):       # the inner axis turns without end: the short way round
            poses[k, 0] = poses[k - 1, 0] + (poses[k, 0] - poses[k - 1, 0] + 180.0) % 360.0 - 180.0
        self.poses = poses
        self.hold_s, self.rest_s = float(hold_s), float(rest_s)
        delta = np.abs(np.diff(poses, axis=0)).max(axis=1) if len(poses) > 1 else np.zeros(0)
        # Peak rate of a cosine move: delta pi / (2 T).
        self.move_s = np.maximum(min_move_s, delta * np.pi / (2.0 * peak_rate_deg_s))
        # Segment k >= 1: move from pose k-1, then hold pose k.
        self.move_starts = self.rest_s + np.concatenate([[0.0], np.cumsum(self.move_s + self.hold_s)[:-1]])

    @property
    def duration_s(self):
        return self.rest_s + float(np.sum(self.move_s + self.hold_s))

    def static_spans(self):
        """(start, end) seconds of every hold, the initial rest first."""
        spans = [(0.0, self.rest_s)]
        for t, m in zip(self.move_starts, self.move_s):
            spans.append((float(t + m), float(t + m + self.hold_s)))
        return spans

    def axis_motion(self, axis, t, physical=True):
        t = np.asarray(t, dtype=float)
        column = 0 if axis == 1 else 1
        k = np.clip(np.searchsorted(self.move_starts, t, side="right"), 1, len(self.poses) - 1) \
            if len(self.poses) > 1 else np.zeros(t.shape, dtype=int)
        if len(self.poses) == 1:
            zeros = np.zeros_like(t)
            return zeros + self.poses[0, column], zeros, zeros
        start = self.poses[k - 1, column]
        delta = self.poses[k, column] - start
        move = self.move_s[k - 1]
        u = np.clip((t - self.move_starts[k - 1]) / move, 0.0, 1.0)
        before = t < self.move_starts[0]
        moving = (u > 0) & (u < 1)
        position = np.where(before, self.poses[0, column], start + delta * (1 - np.cos(np.pi * u)) / 2)
        velocity = np.where(moving, delta * np.pi / (2 * move) * np.sin(np.pi * u), 0.0)
        accel = np.where(moving, delta * (np.pi / move) ** 2 / 2 * np.cos(np.pi * u), 0.0)
        return position, velocity, accel
