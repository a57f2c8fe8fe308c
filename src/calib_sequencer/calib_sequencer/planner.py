"""The shortest procedure that reaches target 1-sigma: candidate poses and rotations, greedy exchange on the Fisher
information, window lengths by a convex allocation, physical time from the table's own motion profiles (docs/planning.md)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import yaml
from autocal_core import kinematics
from autocal_core.yamlfile import brief, finite_number
from calib_solver import prediction
from calib_solver.estimator import SolveError, SolveOptions, design_matrix
from scipy.optimize import minimize

from calib_sequencer import design
from calib_sequencer import plan as plan_module
from calib_sequencer import procedure as procedure_module

MIN_WINDOW_S = 1.0          # below it a window's own sem (tau from ~10 effective frames) is no longer honest
WINDOW_STEP_S = 0.1         # windows are written in tenths of a second
GRID_DEG = 45.0             # the pose grid of the candidates
GROUPS = ("bias", "scale", "misalignment")
AXES = "xyz"


class PlanError(ValueError):
    """Targets or inputs the planner cannot work with; the message names the file and the entry."""


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One possible observation: a pose at rest (accel) or a rotation about one table axis (gyro)."""

    kind: str                      # accel or gyro
    label: str
    reference: tuple               # what the ideal sensor reads (g or deg/s), sensor axes
    poses: tuple = ()              # accel: the (inner, outer) poses that give this reference
    axis: str = ""                 # gyro: inner or outer
    rate: float = 0.0              # gyro: signed rate of that axis, deg/s
    inner: float | None = None     # gyro about the outer axis: the inner angle it needs


# --- candidates ------------------------------------------------------------------------------

def _grid(low, high):
    start = math.ceil(low / GRID_DEG) * GRID_DEG
    return [float(a) for a in np.arange(start, high + 1e-9, GRID_DEG)]


def _direction_label(v, unit):
    names = [f"{'+' if c > 0 else '-'}{a}" for c, a in zip(v, AXES) if abs(c) > 1e-9]
    if len(names) == 1:
        return f"{names[0]} {unit}"
    return f"{unit} along " + "".join(names)


def accel_candidates(limits, mount=None):
    """The gravity directions the poses of the 45-degree grid give, each with every pose that gives it."""
    by_direction = {}
    # The grid, and the cube's corners (outer at +-54.7 and +-125.3 deg): a tetrahedron of four of them is a
    # balanced design with two moves fewer than the six faces.
    corner = round(math.degrees(math.acos(1.0 / math.sqrt(3.0))), 3)
    outers = _grid(limits.outer_min, limits.outer_max) + [a for a in (corner, -corner, 180.0 - corner, corner - 180.0)
                                                          if limits.outer_min <= a <= limits.outer_max]
    for inner in _grid(max(limits.inner_min, -135.0), min(limits.inner_max, 180.0)):
        for outer in outers:
            f = plan_module.static_reference(inner, outer, mount)
            key = tuple(np.round(f, 4) + 0.0)
            by_direction.setdefault(key, []).append((inner, outer))
    return [Candidate("accel", _direction_label(key, "up"), key, tuple(poses)) for key, poses in by_direction.items()]


def gyro_candidates(limits, rates=None, mount=None):
    """Rotations about the inner axis (any pose) and about the outer axis at each inner angle of the grid."""
    top = limits.max_speed
    rates = rates or sorted({r for r in (10.0, 20.0, top) if limits.min_speed <= r <= top})
    out = []
    for rate, sign in itertools.product(rates, (1.0, -1.0)):
        ref = kinematics.angular_rate(0.0, 0.0, sign * rate, 0.0, mount)
        out.append(Candidate("gyro", f"{'+' if sign > 0 else '-'}z {rate:g} deg/s (inner axis)",
                             tuple(np.round(ref, 9) + 0.0), axis="inner", rate=sign * rate))
        for inner in _grid(max(limits.inner_min, -135.0), min(limits.inner_max, 180.0)):
            ref = kinematics.angular_rate(inner, 0.0, 0.0, sign * rate, mount)
            out.append(Candidate("gyro", f"{_direction_label(np.round(ref / rate, 6), 'rate')} {rate:g} deg/s "
                                         f"(outer axis, IA at {inner:g})",
                                 tuple(np.round(ref, 9) + 0.0), axis="outer", rate=sign * rate, inner=inner))
    return out


# --- targets ---------------------------------------------------------------------------------

def targets_like(predicted, layout):
    """{triad: {parameter: sigma}}: as good as a procedure's prediction in every parameter."""
    out = {}
    for name, triad in predicted.items():
        units = "g" if layout.triads[name].kind == "accel" else "deg/s"
        out[name] = {label: sigma for label, sigma, _ in prediction.parameter_sigmas(triad.fit, units)
                     if label.split(" ")[0] in GROUPS}
    return out


def targets_from_mapping(data, layout, source="<targets>"):
    """{triad: {parameter: sigma}} from a target file: per kind (and optionally per triad) a sigma per group.

    accel: {bias: g, scale: 1, misalignment: mrad}, gyro: {bias: deg/s, ...}, triads: {name: {...}};
    optional latitude and heading (where the table stands, for the references)."""
    allowed = {"accel", "gyro", "triads", "latitude", "heading", "name", "description"}
    if not isinstance(data, dict):
        raise PlanError(f"{source}: expected a mapping with accel, gyro or triads")
    unknown = sorted(str(k) for k in set(data) - allowed)
    if unknown:
        raise PlanError(f"{source}: unknown entry {', '.join(unknown)} (allowed: {', '.join(sorted(allowed))})")

    def groups(value, where):
        if not isinstance(value, dict) or not value or set(value) - set(GROUPS):
            raise PlanError(f"{where}: expected a mapping of {', '.join(GROUPS)} to target 1-sigma "
                            f"(got {brief(value)})")
        for key, sigma in value.items():
            if finite_number(sigma) is None or sigma <= 0:
                raise PlanError(f"{where}.{key}: {brief(sigma)} (allowed: a number > 0; bias in g or deg/s, "
                                f"scale relative, misalignment in mrad)")
        return {k: float(v) for k, v in value.items()}

    kinds = {kind: groups(data[kind], f"{source}.{kind}") for kind in ("accel", "gyro") if kind in data}
    triads = data.get("triads") or {}
    if not isinstance(triads, dict):
        raise PlanError(f"{source}.triads: expected a mapping of triad name to targets")
    for name in triads:
        if name not in layout.triads:
            raise PlanError(f"{source}.triads.{brief(name)}: not a triad of the layout "
                            f"(allowed: {', '.join(layout.triads)})")
    out = {}
    for name, triad in layout.triads.items():
        chosen = dict(kinds.get(triad.kind, {}))
        if name in triads:
            chosen.update(groups(triads[name], f"{source}.triads.{name}"))
        if not chosen:
            continue
        entry = {}
        for group, sigma in chosen.items():
            if group == "misalignment":
                entry.update({f"misalignment {a}{b}": sigma for a in AXES for b in AXES if a != b})
            else:
                entry.update({f"{group} {a}": sigma for a in AXES})
        out[name] = entry
    if not out:
        raise PlanError(f"{source}: no targets (give accel, gyro or triads)")
    for key in ("latitude", "heading"):
        if data.get(key) is not None and finite_number(data[key]) is None:
            raise PlanError(f"{source}.{key}: {brief(data[key])} is not a number (deg)")
    return out


# --- information and allocation --------------------------------------------------------------

class _Kind:
    """The information of one kind's candidates for every triad of that kind, and the targets it must reach."""

    def __init__(self, kind, candidates, layout, noise, options, targets):
        self.kind = kind
        self.candidates = candidates
        self.triads = [n for n, t in layout.triads.items() if t.kind == kind and n in targets]
        self.rate = noise.window.internal_rate_hz
        windows = [prediction.Window(k, kind, np.array(c.reference, dtype=float), 1.0,
                                     (0.0, 0.0) if kind == "accel" else (c.inner or 0.0, 0.0),
                                     (0.0, 0.0) if kind == "accel" else
                                     ((c.rate, 0.0) if c.axis == "inner" else (0.0, c.rate)),
                                     None if kind == "accel" else np.zeros(3))
                   for k, c in enumerate(candidates)]
        # rows[k]: the estimator's regressors of candidate k; scale[t, i] = weight per second / rms^2
        self.rows = None
        self.checks = []      # (triad axis i, index in the p x p covariance, 1/(rms^2 target^2) max over triads)
        for name in self.triads:
            x, _, extra = design_matrix(name, prediction.nominal_observations(name, windows, noise), options)
            self.rows = x
            rms = np.asarray(noise.rms[name], dtype=float)
            for label, sigma in targets[name].items():
                group, axes = label.split(" ")
                i = AXES.index(axes[0])
                column = 3 if group == "bias" else (i if group == "scale" else AXES.index(axes[1]))
                shown = 1e3 if group == "misalignment" else 1.0     # rad -> mrad, as the targets are given
                self.checks.append((i, column, (rms[i] * shown / sigma) ** 2))
        # Per (axis, column) keep the hardest (largest rms^2 / target^2) requirement.
        hardest = {}
        for i, column, ratio in self.checks:
            hardest[(i, column)] = max(hardest.get((i, column), 0.0), ratio)
        self.hardest = [(i, column, ratio) for (i, column), ratio in hardest.items()]
        self.layout, self.noise, self.options = layout, noise, options
        self.rest_rows = None     # gyro_at_rest: the regressors of the other kind's windows at rest ...
        self.rest_times = None    # ... and their lengths (s), which this kind's allocation may stretch
        self.free_inners = set()  # inner angles the other kind's poses visit: a rotation there needs no move

    def set_rest_windows(self, items):
        """gyro_at_rest: the STATIC windows (accel candidate, seconds) the gyros average too, against the Earth rate
        at their poses. Every allocation of this kind counts them, and may lengthen them (at their own cost: no
        motion) where that is cheaper than rotating longer (None: no such windows)."""
        if not items:
            self.rest_rows, self.rest_times, self.free_inners = None, None, set()
            return
        windows = [prediction.Window(k, "gyro", np.zeros(3), t, c.poses[0], (0.0, 0.0),
                                     np.array(c.reference, dtype=float)) for k, (c, t) in enumerate(items)]
        name = self.triads[0]
        # The Earth rate at the poses is far below the rotations' rates: the rows are [~0, 1] (and the force).
        self.rest_rows, _, _ = design_matrix(name, prediction.nominal_observations(name, windows, self.noise),
                                             self.options)
        self.rest_times = np.array([t for _, t in items], dtype=float)
        self.free_inners = {round(((pose[0] + 180.0) % 360.0) - 180.0, 6) for c, _ in items for pose in c.poses}

    def _load(self, x, times):
        """max over checks of sigma^2 / target^2 for windows of regressors x and lengths `times` (inf: singular)."""
        w = np.asarray(times, dtype=float) * self.rate   # internal samples: information per unit rms^2
        if not len(w) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            return math.inf
        info = (x * w[:, None]).T @ x
        try:
            cov = np.linalg.inv(info)
        except np.linalg.LinAlgError:
            return math.inf
        if not np.all(np.isfinite(cov)) or np.linalg.cond(info) > 1e12:
            return math.inf
        return max(cov[c, c] * ratio for _, c, ratio in self.hardest)

    def load(self, chosen, times):
        """max over checks of sigma^2 / target^2 for windows `times` (s) of the chosen candidates (inf: singular)."""
        return self._load(self.rows[list(chosen)], times)

    def allocate(self, chosen, upper=None):
        """Window lengths (s) of the chosen candidates that reach every target in the least total time, or None.

        With windows at rest (gyro_at_rest), their lengths follow the chosen ones': at least what they had."""
        n = len(chosen)
        rest = self.rest_rows is not None
        if n == 0 or (n < self.rows.shape[1] and not rest):
            return None
        x = self.rows[list(chosen)]
        lo = np.full(n, MIN_WINDOW_S)
        hi = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float)
        if rest:
            x = np.vstack([x, self.rest_rows])
            lo = np.concatenate([lo, self.rest_times])
            hi = np.concatenate([hi, np.full(len(self.rest_times), np.inf)])
        load = self._load(x, lo)
        if not math.isfinite(load):
            return None
        if np.any(hi < lo):
            return None
        t0 = np.minimum(lo * max(1.0, load), hi)
        # A feasible start: stretch the windows not at their bound until every target holds.
        for _ in range(100):
            load = self._load(x, t0)
            if load <= 1.0:
                break
            free = t0 < hi - 1e-9
            if not free.any():
                return None
            t0 = np.where(free, np.minimum(t0 * load * 1.0001, hi), t0)
        else:
            return None
        unit = float(np.mean(t0))        # the solver works on t / unit: well scaled whatever the targets

        def constraints(u):
            info = (x * (np.maximum(u, 0.0) * unit * self.rate)[:, None]).T @ x
            try:
                cov = np.linalg.inv(info)
            except np.linalg.LinAlgError:     # a trial step of the solver that loses a direction: infeasible
                return np.full(len(self.hardest), -1e6)
            return np.array([1.0 - cov[c, c] * ratio for _, c, ratio in self.hardest])

        result = minimize(lambda u: float(np.sum(u)), t0 / unit, jac=lambda u: np.ones_like(u), method="SLSQP",
                          bounds=[(l / unit, h / unit if np.isfinite(h) else None) for l, h in zip(lo, hi)],
                          constraints=[{"type": "ineq", "fun": constraints}], options={"maxiter": 300, "ftol": 1e-9})
        t = np.maximum(result.x * unit, lo)
        if not result.success or self._load(x, t) > 1.0 + 1e-6 or np.sum(t) > np.sum(t0):
            t = t0
        return t


# --- procedures from selections --------------------------------------------------------------

def _fmt(value):
    value = float(value)
    return int(value) if value == int(value) else round(value, 3)


def _accel_steps(selection, start, limits):
    """STATIC steps in the order, and at the pose options, of the shortest path of moves from `start`.

    An exact shortest open path (dynamic programming over subsets, Held-Karp) over the poses' options, with the
    move times of the table's profiles: a few poses, a few options each, so it is cheap."""
    items = list(selection)
    if not items:
        return [], start
    if len(items) > 12:
        raise PlanError(f"{len(items)} poses: the path search takes at most 12")
    options = [list(dict.fromkeys(c.poses)) for c, _ in items]

    def move(a, b):
        return plan_module._move_time(limits, a, b) if a != b else 0.0

    # best[(subset, k, o)] = (time, previous state): path from start through `subset`, ending at item k, option o.
    best = {}
    for k, opts in enumerate(options):
        for o, pose in enumerate(opts):
            best[(1 << k, k, o)] = (move(start, pose), None)
    full = (1 << len(items)) - 1
    for subset in range(1, full + 1):
        for k in range(len(items)):
            if not subset >> k & 1:
                continue
            for o in range(len(options[k])):
                state = best.get((subset, k, o))
                if state is None:
                    continue
                for j in range(len(items)):
                    if subset >> j & 1:
                        continue
                    for q, pose in enumerate(options[j]):
                        key = (subset | 1 << j, j, q)
                        value = state[0] + move(options[k][o], pose)
                        if key not in best or value < best[key][0]:
                            best[key] = (value, (subset, k, o))
    end = min((key for key in best if key[0] == full), key=lambda key: best[key][0])
    path = []
    key = end
    while key is not None:
        path.append(key)
        key = best[key][1]
    steps = []
    for _, k, o in reversed(path):
        cand, t = items[k]
        pose = options[k][o]
        steps.append({"command": "STATIC", "pos_ia": _fmt(pose[0]), "pos_oa": _fmt(pose[1]), "time": _fmt(t),
                      "note": cand.label})
    return steps, options[end[1]][end[2]]


def _gyro_groups(selection, pose):
    """Rotations grouped: about the inner axis (where the table is), then about the outer axis per inner angle,
    nearest inner angle first; directions alternate in each group so the cable unwinds."""
    inner = [s for s in selection if s[0].axis == "inner"]
    outer = {}
    for s in selection:
        if s[0].axis == "outer":
            outer.setdefault(s[0].inner, []).append(s)
    order = sorted(outer, key=lambda a: abs(((a - pose[0]) + 180.0) % 360.0 - 180.0))
    groups = [(None, inner)] if inner else []
    groups += [(a, outer[a]) for a in order]
    out = []
    for angle, items in groups:
        plus = sorted((s for s in items if s[0].rate > 0), key=lambda s: -abs(s[0].rate))
        minus = sorted((s for s in items if s[0].rate < 0), key=lambda s: -abs(s[0].rate))
        out.append((angle, plus, minus))
    return out


def _outer_sequence(items, wrap, limits, timing):
    """Rotations about the outer axis in an order that turns towards home whenever one still can, and the
    largest |wrap| (deg) it reaches from `wrap`."""
    out, left, peak = [], list(items), abs(wrap)
    while left:
        towards = [s for s in left if s[0].rate * wrap <= 0] or left
        pick = max(towards, key=lambda s: abs(s[0].rate) * s[1])
        left.remove(pick)
        out.append(pick)
        hold = timing.rate_settle_time + pick[1] + timing.stop_latency + timing.table_rotate_slack
        wrap += limits.rotation_travel(pick[0].rate, hold)
        peak = max(peak, abs(wrap))
    return out, peak


def _alternate(first, second):
    return [s for pair in itertools.zip_longest(first, second) for s in pair if s is not None]


def _same_angle(a, b):
    return b is not None and abs(((a - b) + 180.0) % 360.0 - 180.0) < 1e-6


def _rotation_step(cand, t, searching):
    step = {"command": "ROTATE", "speed_ia" if cand.axis == "inner" else "speed_oa": _fmt(cand.rate),
            "time": _fmt(t), "note": cand.label}
    if searching:
        step["reference"] = [float(v) for v in cand.reference]
    return step


def _attach(block, gyro, searching):
    """Rotations run at the poses of the STATIC steps where they need no move: about the inner axis at any pose,
    about the outer axis where the inner angle is theirs; each towards home on its axis where it can. Returns the
    steps and the rotations left over."""
    out = [[step] for step in block]
    used, left = set(), []
    for cand, t in sorted(gyro, key=lambda s: s[0].axis != "outer"):
        field = "pos_oa" if cand.axis == "outer" else "pos_ia"
        options = [k for k, step in enumerate(block) if k not in used
                   and (cand.axis == "inner" or _same_angle(step["pos_ia"], cand.inner))]
        if not options:
            left.append((cand, t))
            continue
        k = min(options, key=lambda k: (block[k][field] * cand.rate > 0, -abs(block[k][field])))
        used.add(k)
        out[k].append(_rotation_step(cand, t, searching))
    return [step for group in out for step in group], left


def build_steps(accel, gyro, limits, timing, gyro_first, latitude=None, heading=None, mount=None, searching=False,
                attach=False):
    """The step list of a selection (lists of (candidate, window s)); accel block and gyro block in either order,
    or (attach) the rotations run at the poses at rest where they need no move and the rest after them.

    searching: rotations carry their nominal reference, so that timing a candidate skips the window means
    of the automatic references (the times are the same)."""
    steps = [{"command": "HOME"}]

    def pose_now():
        proc = _procedure(steps, "partial", 1e9, latitude, heading, limits)
        return plan_module.make_plan(proc, limits, timing, mount=mount).steps[-1].pose_after

    def add_gyro(gyro=gyro):
        for angle, plus, minus in _gyro_groups(gyro, pose_now()):
            outer = min(max(pose_now()[1], limits.outer_min), limits.outer_max)
            if angle is None:
                items = _alternate(plus, minus)
            else:
                items, peak = _outer_sequence(plus + minus, outer, limits, timing)
                if peak > limits.cable_wrap - 5.0:      # from here the cable would not do: start from home
                    outer = 0.0
                    items, _ = _outer_sequence(plus + minus, outer, limits, timing)
            for k, (cand, t) in enumerate(items):
                step = {"command": "ROTATE"}
                if k == 0 and angle is not None:
                    step.update({"pos_ia": _fmt(angle), "pos_oa": _fmt(round(outer, 3))})
                step.update(_rotation_step(cand, t, searching))
                steps.append(step)

    def add_accel():
        block, _ = _accel_steps(accel, pose_now(), limits)
        steps.extend(block)

    if attach:
        block, _ = _accel_steps(accel, pose_now(), limits)
        attached, left = _attach(block, gyro, searching)
        steps.extend(attached)
        if left:
            add_gyro(left)
        return steps
    for part in ((add_gyro, add_accel) if gyro_first else (add_accel, add_gyro)):
        part()
    return steps


def _procedure(steps, name, time_limit, latitude, heading, limits, description="", gyro_at_rest=False):
    data = {"name": name, "time_limit": time_limit}
    if description:
        data["description"] = description
    if latitude is not None:
        data["latitude"] = latitude
        data["heading"] = heading or 0.0
    if gyro_at_rest:
        data["gyro_at_rest"] = True
    data["steps"] = steps
    return procedure_module.from_mapping(data, source=name, limits=limits)


@dataclasses.dataclass
class Result:
    """A planned procedure: its text, plan and prediction, and the search that found it."""

    text: str
    plan: object
    predicted: dict
    evaluations: int


class _Search:
    def __init__(self, kinds, limits, timing, latitude, heading, mount):
        self.kinds = kinds
        self.limits, self.timing = limits, timing
        self.latitude, self.heading, self.mount = latitude, heading, mount
        self.evaluations = 0
        self.cache = {}
        self.rest_key = {}       # kind -> the other kind's design whose windows it also averages (gyro_at_rest)
        self.gyro_at_rest = False

    def set_rest(self, accel_design):
        """gyro_at_rest: the gyro designs that follow average the windows of this accel design too."""
        if "gyro" not in self.kinds or "accel" not in self.kinds or not self.gyro_at_rest:
            return
        key = tuple(sorted(accel_design))
        t = self.windows("accel", accel_design)
        cands = self.kinds["accel"].candidates
        self.kinds["gyro"].set_rest_windows([(cands[k], tk) for k, tk in zip(key, t)] if t is not None else None)
        self.rest_key["gyro"] = key

    def upper(self, kind, chosen):
        """Longest window of each candidate: an outer-axis rotation must fit the cable wrap from about home."""
        out = []
        for k in chosen:
            c = self.kinds[kind].candidates[k]
            if kind == "gyro" and c.axis == "outer":
                budget = self.limits.cable_wrap - 30.0
                out.append(max(0.0, budget / abs(c.rate) - self.timing.rate_settle_time - self.timing.stop_latency
                               - self.timing.table_rotate_slack - abs(c.rate) / self.limits.accel))
            else:
                out.append(np.inf)
        return out

    def windows(self, kind, chosen):
        key = (kind, self.rest_key.get(kind), tuple(sorted(chosen)))
        if key not in self.cache:
            chosen = key[2]
            t = self.kinds[kind].allocate(chosen, self.upper(kind, chosen))
            if t is not None:
                t = np.ceil(t / WINDOW_STEP_S - 1e-6) * WINDOW_STEP_S
            self.cache[key] = t
        return self.cache[key]

    def steps(self, selection):
        """(physical time, steps) of a selection {kind: chosen indices}; inf when it cannot run."""
        self.evaluations += 1
        parts, rest_times = {}, None
        for kind, chosen in selection.items():
            if not chosen:
                parts[kind] = []
                continue
            t = self.windows(kind, chosen)
            if t is None:
                return math.inf, None
            cands = self.kinds[kind].candidates
            parts[kind] = [(cands[k], tk) for k, tk in zip(sorted(chosen), t)]
            if len(t) > len(chosen):
                rest_times = t[len(chosen):]      # gyro_at_rest: the accel windows as the gyros need them
        if rest_times is not None and parts.get("accel"):
            parts["accel"] = [(c, max(tk, tr)) for (c, tk), tr in zip(parts["accel"], rest_times)]
        best = (math.inf, None)
        orders = [(True, False), (False, False)] + ([(False, True)] if self.gyro_at_rest else [])
        for gyro_first, attach in orders:
            steps = build_steps(parts.get("accel", []), parts.get("gyro", []), self.limits, self.timing, gyro_first,
                                self.latitude, self.heading, self.mount, searching=True, attach=attach)
            proc = _procedure(steps, "candidate", 1e9, self.latitude, self.heading, self.limits,
                              gyro_at_rest=self.gyro_at_rest)
            plan = plan_module.make_plan(proc, self.limits, self.timing, mount=self.mount)
            if not plan.issues and plan.total_time < best[0]:
                best = (plan.total_time, (parts, gyro_first, attach))
        return best

    def overhead(self, kind, chosen):
        """Seconds besides the windows a kind's candidates cost, estimated without ordering them: a settle and a
        quarter-turn move per pose; ramps, rate settling and stop per rotation, a quarter-turn move per inner angle."""
        lim, timing = self.limits, self.timing
        quarter = plan_module._move_time(lim, (0.0, 0.0), (90.0, 0.0))
        cands = [self.kinds[kind].candidates[k] for k in chosen]
        if kind == "accel":
            return len(cands) * (timing.settle_time + quarter)
        total = 0.0
        for c in cands:
            total += 2 * abs(c.rate) / lim.accel + timing.rate_settle_time
        # An inner angle the poses at rest visit costs no move: the rotation runs there (gyro_at_rest).
        free = self.kinds[kind].free_inners
        return total + len({c.inner for c in cands if c.axis == "outer" and c.inner not in free}) * quarter

    def proxy(self, kind, chosen):
        """The exchange's objective: allocated window time plus the overhead estimate (inf: cannot reach)."""
        t = self.windows(kind, chosen)
        self.evaluations += 1
        if t is None:
            return math.inf
        rest = self.kinds[kind].rest_times
        extra = 0.0 if rest is None else float(np.sum(rest))      # what the windows at rest had anyway
        return float(np.sum(t)) - extra + self.overhead(kind, chosen)

    def improve(self, selection, kind, max_rounds=30):
        """Greedy exchange for one kind on the Fisher information: drop a candidate, else swap one in for one out
        (first improvement), while the objective falls."""
        current = frozenset(selection[kind])
        value = self.proxy(kind, current)
        universe = range(len(self.kinds[kind].candidates))
        for _ in range(max_rounds):
            trials = [current - {k} for k in sorted(current)]
            trials += [(current - {k}) | {j} for k in sorted(current) for j in universe if j not in current]
            for trial in trials:
                v = self.proxy(kind, trial)
                if v < value - 1e-6:
                    current, value = trial, v
                    break
            else:
                break
        return set(current), value


def _starts(kinds):
    """Start designs of the exchange, per kind: the six faces and the two tetrahedra of cube corners (accel);
    +-z, +-x, +-y at the top rate, and every rate about +-x, +-y, +-z (gyro; for targets that need more scale
    information than the cable lets one rotation give). A single exchange cannot turn six faces into a tetrahedron."""
    starts = {}
    if "accel" in kinds:
        refs = [np.array(c.reference) for c in kinds["accel"].candidates]
        faces = {k for k, r in enumerate(refs) if np.count_nonzero(np.abs(r) > 1e-6) == 1}
        corners = [k for k, r in enumerate(refs) if np.all(np.abs(np.abs(r) - 1 / math.sqrt(3)) < 1e-3)]
        starts["accel"] = [faces] + [{k for k in corners if np.prod(np.sign(refs[k])) == sign} for sign in (1, -1)]
        starts["accel"] = [s for s in starts["accel"] if len(s) >= 4]
    if "gyro" in kinds:
        top = max(abs(c.rate) for c in kinds["gyro"].candidates)
        cands = kinds["gyro"].candidates
        starts["gyro"] = [{k for k, c in enumerate(cands) if abs(c.rate) == top and (c.axis == "inner" or c.inner in
                                                                                    (0.0, 90.0))},
                          {k for k, c in enumerate(cands) if c.axis == "inner" or c.inner in (0.0, 90.0, 180.0, -90.0)}]
    return starts


def _starts_like(plan, kinds):
    """A start per kind from a procedure's own windows, where they are candidates (the --like procedure's design)."""
    out = {}
    for kind, found in kinds.items():
        chosen = set()
        for ps in plan.steps:
            if ps.kind != kind:
                continue
            step = ps.step
            for k, c in enumerate(found.candidates):
                if kind == "accel":
                    hit = np.allclose(plan_module.static_reference(*ps.window_pose), c.reference, atol=1e-3)
                elif step.speed_ia and not step.speed_oa:
                    hit = c.axis == "inner" and c.rate == step.speed_ia
                elif step.speed_oa and not step.speed_ia:
                    inner = ((ps.window_pose[0] + 180.0) % 360.0) - 180.0
                    hit = (c.axis == "outer" and c.rate == step.speed_oa
                           and abs(((c.inner - inner + 180.0) % 360.0) - 180.0) < 1e-6)
                else:
                    hit = False
                if hit:
                    chosen.add(k)
                    break
        if chosen:
            out[kind] = chosen
    return out


def plan_procedure(targets, layout, noise, limits, timing=plan_module.Timing(), options=SolveOptions(),
                   latitude=None, heading=None, name="planned", description="", mount=None, log=None, like=None):
    """The shortest procedure found that reaches every target sigma; PlanError when none does.

    like: the plan of a procedure whose own windows are one more start of the exchange."""
    kinds = {}
    for kind, cands in (("accel", accel_candidates(limits, mount)), ("gyro", gyro_candidates(limits, mount=mount))):
        if any(layout.triads[n].kind == kind for n in targets):
            kinds[kind] = _Kind(kind, cands, layout, noise, options, targets)
    if not kinds:
        raise PlanError("no targets for any triad of the layout")
    search = _Search(kinds, limits, timing, latitude, heading, mount)
    # At rest the gyros read their bias and the Earth rate: with a latitude the STATIC windows calibrate them too.
    search.gyro_at_rest = latitude is not None and "accel" in kinds and "gyro" in kinds
    starts = _starts(kinds)
    for kind, start in (_starts_like(like, kinds) if like is not None else {}).items():
        starts[kind].append(start)

    def designs(kind):
        out = []
        for start in starts[kind]:
            chosen, value = search.improve({kind: start}, kind)
            if math.isfinite(value) and chosen not in out:
                out.append(chosen)
                if log:
                    log(f"{kind}: {len(chosen)} windows, {value:.1f} s of windows and estimated motion")
        return out

    # The designs of each kind combined, timed exactly (the table's profiles, the order of the blocks); with
    # gyro_at_rest the gyro designs are sought for each accel design, whose windows they average too.
    combinations = []
    accel_designs = designs("accel") if "accel" in kinds else [None]
    for accel in accel_designs:
        if "gyro" not in kinds:
            combinations.append({"accel": accel})
            continue
        if accel is not None:
            search.set_rest(accel)
        for gyro in designs("gyro"):
            combinations.append({k: v for k, v in (("accel", accel), ("gyro", gyro)) if v is not None})
    selection, best = None, math.inf
    for trial in combinations:
        if "accel" in trial:
            search.set_rest(trial["accel"])
        value, _ = search.steps(trial)
        if value < best:
            selection, best = trial, value
    if selection is None:
        raise PlanError("no design reaches the targets within the table's limits")
    if "accel" in selection:
        search.set_rest(selection["accel"])
    gyro_at_rest = search.gyro_at_rest
    # The allocation is asymptotic in the window noise; the estimator's own prediction decides, windows grow if not.
    for _ in range(6):
        total, found = search.steps(selection)
        if found is None:
            raise PlanError("the planned procedure cannot run within the table's limits")
        parts, gyro_first, attach = found
        steps = build_steps(parts.get("accel", []), parts.get("gyro", []), limits, timing, gyro_first, latitude,
                            heading, mount, attach=attach)
        proc = _procedure(steps, name, 1.0, latitude, heading, limits, description, gyro_at_rest)
        plan = plan_module.make_plan(proc, limits, timing, mount=mount)
        time_limit = float(math.ceil((plan.total_time * 1.5 + 60.0) / 10.0) * 10.0)
        proc = _procedure(steps, name, time_limit, latitude, heading, limits, description, gyro_at_rest)
        plan = plan_module.validate(proc, limits, timing, mount=mount)
        try:
            predicted = design.predict(plan, layout, noise, options)
        except SolveError as exc:
            raise PlanError(f"the planned procedure cannot be solved: {exc}") from None
        worst = {kind: 1.0 for kind in kinds}
        for triad, wanted in targets.items():
            got = dict((label, sigma) for label, sigma, _ in prediction.parameter_sigmas(
                predicted[triad].fit, "g" if layout.triads[triad].kind == "accel" else "deg/s"))
            kind = layout.triads[triad].kind
            worst[kind] = max([worst[kind]] + [got[label] / sigma for label, sigma in wanted.items()])
        if all(w <= 1.0 + 1e-9 for w in worst.values()):
            text = procedure_text(steps, name, time_limit, latitude, heading, description, gyro_at_rest)
            final = plan_module.validate(procedure_module.parse(text, name, limits), limits, timing, mount=mount)
            return Result(text, final, predicted, search.evaluations)
        for kind, w in worst.items():
            if w > 1.0:
                for key, t in list(search.cache.items()):
                    if key[0] == kind and t is not None:
                        search.cache[key] = np.ceil(t * w * w * 1.001 / WINDOW_STEP_S - 1e-6) * WINDOW_STEP_S
        if worst.get("accel", 1.0) > 1.0 and "accel" in selection:
            search.set_rest(selection["accel"])      # the stretched accel windows are the gyros' too
    raise PlanError("the planned windows do not reach the targets after 6 corrections")


def procedure_text(steps, name, time_limit, latitude, heading, description="", gyro_at_rest=False):
    """The procedure file, one flow-style line per step as the shipped procedures are written."""
    lines = [f"# Planned by `autocal plan` (docs/planning.md): {description}".rstrip(": ") if description else
             "# Planned by `autocal plan` (docs/planning.md).",
             f"name: {name}", f"time_limit: {_fmt(time_limit)}"]
    if latitude is not None:
        lines += [f"latitude: {_fmt(latitude)}", f"heading: {_fmt(heading or 0.0)}"]
    if gyro_at_rest:
        lines += ["# The STATIC windows calibrate the gyros too: at rest they read the Earth rate (their bias).",
                  "gyro_at_rest: true"]
    lines.append("steps:")
    for step in steps:
        lines.append("  - " + yaml.safe_dump(step, default_flow_style=True, sort_keys=False, width=1000).strip())
    return "\n".join(lines) + "\n"
