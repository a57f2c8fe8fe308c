"""Frames damaged on a link without checksum (a byte flipped inside a finite value) are left out of the averages.

The frames come from the simulated unit (error model, firmware chain, quantisation) over a six-position set, go
through the bridge's decoder (which drops what it can prove damaged: non-finite values, bad counters) and are
averaged by calib_sequencer.window.evaluate as a run and its replay do. The calibration from flipped frames must
keep the truth rule of bench/soak.py (at most 2 of 64 parameters beyond 3 sigma, none beyond 4.5; gyro_hi's
x and z axes, gyro_lo's channels, counted once), and the rule
must never leave out a frame of a clean run.
"""

import pathlib

import numpy as np
import pytest
import yaml

from autocal_core.layout import load_layout
from calib_sequencer import plan as plan_module
from calib_sequencer import window as window_module
from calib_solver.estimator import solve
from calib_solver.report import shared_axes, truth_errors, truth_z
from calib_solver.synthetic import GYRO_TURNS, SIX_POSES
from imu_bridge.decoder import FrameDecoder
from rig_sim.error_model import load_error_model
from rig_sim.sensor_unit import SensorUnit

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYOUT = load_layout(ROOT / "src" / "autocal_core" / "layouts" / "scc4.yaml")
MODEL_FILE = ROOT / "src" / "rig_sim" / "config" / "error_model_scc4.yaml"
SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"
LATITUDE = 49.2             # the simulated unit's (SensorUnit's default) and the procedures': Earth rate in references
RATE = 30.0                 # deg/s: a whole turn in 12 s
STATIC_FRAMES = 100         # 2 s at 50 Hz
SETTLE_FRAMES = 50          # after each change of pose or rate: the firmware filter's transient
HEADER = len(LAYOUT.frame_id) + 8 + 4   # sync, ID and counter: flips there are the decoder's to catch


class Motion:
    """The table for SensorUnit: the axes at a pose from t0, turning at constant rates (our own motion source)."""

    def __init__(self):
        self.set((0.0, 0.0), (0.0, 0.0), 0.0)

    def set(self, pose, rates, t0):
        self.pose, self.rates, self.t0 = pose, rates, t0

    def axis_motion(self, axis, t, physical=True):
        t = np.asarray(t, dtype=float)
        k = axis - 1
        return self.pose[k] + self.rates[k] * (t - self.t0), np.full_like(t, self.rates[k]), np.zeros_like(t)


def six_position_plan():
    """(kind, pose, speed, frames) of each window: six poses at rest, twelve whole turns (Earth rate cancels)."""
    plan = [("accel", pose, (0.0, 0.0), STATIC_FRAMES) for pose in SIX_POSES]
    return plan + [("gyro", (float(ia), float(oa)), (sia * RATE, soa * RATE), int(360.0 / RATE * LAYOUT.rate_hz))
                   for ia, oa, sia, soa in GYRO_TURNS]


def short_plan():
    """The windows of procedures/short.yaml (what bench/soak.py runs): just enough to determine every triad,
    so the solver has no redundancy to catch a damaged observation by."""
    steps = yaml.safe_load(SHORT.read_text())["steps"]
    plan, pose = [], (0.0, 0.0)
    for step in steps:
        count = int(step.get("time", 0) * LAYOUT.rate_hz)
        if step["command"] == "STATIC":
            pose = (float(step["pos_ia"]), float(step["pos_oa"]))
            plan.append(("accel", pose, (0.0, 0.0), count))
        elif step["command"] == "ROTATE":
            plan.append(("gyro", pose, (float(step.get("speed_ia", 0)), float(step.get("speed_oa", 0))), count))
    return plan


def simulated_windows(plan, seed):
    """(model, unit, windows): each window (kind, pose at its start, speed, counters, values) of a plan."""
    model = load_error_model(MODEL_FILE, LAYOUT, seed=seed)
    table = Motion()
    unit = SensorUnit(LAYOUT, model, table, seed=seed, start_time=0.0)
    windows = []
    for kind, pose, speed, count in plan:
        table.set(pose, speed, unit.sample_time(unit.next_sample))
        unit.frames(SETTLE_FRAMES)
        start = (pose[0] + speed[0] * SETTLE_FRAMES / LAYOUT.rate_hz, pose[1] + speed[1] * SETTLE_FRAMES / LAYOUT.rate_hz)
        counters, values = unit.frames(count)
        windows.append((kind, start, speed, counters, values))
    return model, unit, windows


def decoded(unit, windows, flip_probability, seed):
    """What the bridge hands out for the windows' frames, a byte flipped inside the values of some of them."""
    rng = np.random.default_rng(seed)
    decoder = FrameDecoder(LAYOUT)
    out, flipped = [], 0
    for _, _, _, counters, values in windows:
        data = bytearray()
        for frame in unit.encode(counters, values):
            if rng.random() < flip_probability:
                frame = bytearray(frame)
                frame[int(rng.integers(HEADER, len(frame)))] ^= int(rng.integers(1, 256))
                flipped += 1
            data += frame
        out += decoder.feed(bytes(data)) + decoder.idle() + decoder.flush()
    return [(f.counter, np.asarray(f.values, dtype=float)) for f in out], flipped


def observations(windows, frames):
    """Every window averaged as the sequencer does: (observations, {step: {triad: frames left out}})."""
    result, rejected = [], {}
    for step, (kind, pose, speed, counters, _) in enumerate(windows, start=1):
        window = window_module.Window(kind, len(counters))
        window.arm(0)
        for counter, values in frames:
            if counters[0] <= counter <= counters[-1]:
                window.add(counter, values, counter)
        window.first_counter, window.last_counter = int(counters[0]), int(counters[-1])
        triads = window_module.triads_of(LAYOUT, kind)
        if kind == "accel":
            reference = plan_module.static_reference(*pose)
            force = None
        else:
            duration = len(counters) / LAYOUT.rate_hz
            reference = plan_module.rotation_reference(*pose, *speed, duration, LATITUDE)
            force = plan_module.mean_specific_force(*pose, *speed, duration)
        spec = window_module.window_spec(step, kind, window, LAYOUT.rate_hz, triads,
                                         references={t.name: reference for t in triads}, pose=pose, speed=speed,
                                         force=force)
        left_out = {}
        result += window_module.evaluate(spec, window.frames, LAYOUT, left_out)
        if left_out:
            rejected[step] = left_out
    return result, rejected


def truth_rule(model, obs):
    """(within the rule?, parameters beyond 3 sigma, largest |error|/sigma) of the calibration from obs."""
    try:
        calibration = solve(obs)
    except (ValueError, np.linalg.LinAlgError):     # observations far off the model (the solver refuses them)
        return False, 64, np.inf
    # Each physical estimate once: gyro_hi's x and z axes are gyro_lo's channels (64 of the 72 parameters).
    z = truth_z(calibration, model.truth_triads(), shared_axes(LAYOUT))
    beyond = sum(not v <= 3.0 for v in z)
    assert len(z) == 64
    return beyond <= 2 and max(z) <= 4.5, beyond, max(z)


def parameters(obs):
    """(estimates, sigmas) of every parameter of the calibration from obs, in one order."""
    calibration = solve(obs)
    entries = [e for triad in calibration.triads.values() for e in truth_errors(triad, triad.matrix)]
    return np.array([e["estimate"] for e in entries]), np.array([e["sigma"] for e in entries])


def plain_mean(monkeypatch):
    """Averages without the rule from here on (every frame kept)."""
    monkeypatch.setattr(window_module, "damaged", lambda columns, floors: np.zeros(len(columns), dtype=bool))


# Seeds whose clean run keeps the rule with a margin (largest below 3 sigma): clean short runs miss it now
# and then (about 3 in 100: a 1 s window's sem is an estimate of its own, docs/estimation.md), and the first
# check below is against the clean calibration anyway.
@pytest.mark.parametrize("seed", [22, 31, 34])
def test_bytes_flipped_inside_finite_values_are_left_out_and_the_calibration_keeps_the_truth_rule(seed, monkeypatch):
    model, unit, windows = simulated_windows(short_plan(), seed)
    clean, _ = observations(windows, decoded(unit, windows, flip_probability=0.0, seed=seed)[0])
    frames, flipped = decoded(unit, windows, flip_probability=0.2, seed=seed)
    assert flipped > 50
    obs, rejected = observations(windows, frames)
    left_out = sum(n for step in rejected.values() for n in step.values())
    # Many flips change a value by less than its noise (a low mantissa byte, a value near 0) or a field the
    # window does not average (the accelerometers during a rotation): those stay, harmless.
    assert 0 < left_out < flipped * len(LAYOUT.triads)
    # The calibration from the damaged stream is the clean one's to a fraction of its sigma, and keeps the rule.
    estimate, sigma = parameters(obs)
    clean_estimate, _ = parameters(clean)
    assert np.max(np.abs(estimate - clean_estimate) / sigma) < 0.5
    ok, beyond, largest = truth_rule(model, obs)
    assert ok, f"{beyond} of 64 parameters beyond 3 sigma, largest {largest:.2f} sigma"
    # The same frames averaged without the rule: the damage reaches the calibration (the test can fail).
    plain_mean(monkeypatch)
    plain, none_left_out = observations(windows, frames)
    assert not none_left_out
    try:
        plain_estimate, _ = parameters(plain)
    except (ValueError, np.linalg.LinAlgError):   # observations so far off the model that the solver refuses them
        return
    assert np.max(np.abs(plain_estimate - clean_estimate) / sigma) > 100


@pytest.mark.parametrize("plan", [six_position_plan, short_plan])
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_the_rule_leaves_out_no_frame_of_a_clean_run(plan, seed, monkeypatch):
    model, unit, windows = simulated_windows(plan(), seed)
    frames, flipped = decoded(unit, windows, flip_probability=0.0, seed=seed)
    assert flipped == 0 and len(frames) == sum(len(w[3]) for w in windows)
    obs, rejected = observations(windows, frames)
    assert rejected == {}
    plain_mean(monkeypatch)
    plain, _ = observations(windows, frames)
    assert [(o.raw.tolist(), o.sem.tolist(), o.temperature) for o in obs] == \
        [(o.raw.tolist(), o.sem.tolist(), o.temperature) for o in plain]
    if plan is six_position_plan:    # whole paired turns: Earth rate cancels, the truth rule is the solver's
        ok, beyond, largest = truth_rule(model, obs)
        assert ok, f"{beyond} of 64 parameters beyond 3 sigma, largest {largest:.2f} sigma"


def test_honest_correlated_noise_never_reaches_the_threshold():
    """20,000 windows of 50 frames of the firmware's filtered noise (AR(1), tau about 5): none left out."""
    rng = np.random.default_rng(8)
    phi = 0.67                                                          # tau = (1 + phi) / (1 - phi), about 5
    noise = rng.standard_normal((20_000, 50 + 50, 6))
    for k in range(1, noise.shape[1]):
        noise[:, k] = phi * noise[:, k - 1] + np.sqrt(1 - phi * phi) * noise[:, k]
    windows = 1e-3 * noise[:, 50:] + 1.0                                # 1 mg of noise on 1 g, settled
    floors = [window_module.REJECT_FLOOR["accel"]] * 3 + [window_module.REJECT_FLOOR["temp"]] * 3
    assert sum(window_module.damaged(w, [0.0] * 6).sum() for w in windows[:2000]) == 0    # without the floor
    assert sum(window_module.damaged(w, floors).sum() for w in windows) == 0
