"""Averaging windows chosen by sample counter: what opens them, what they hold, and what they average to."""

import pathlib

import numpy as np
import pytest
import yaml
from calib_solver import observations as obs_module
from autocal_core.layout import load_layout

from calib_sequencer import window as window_module

LAYOUT = load_layout(pathlib.Path(__file__).resolve().parents[2] / "autocal_core" / "layouts" / "scc4.yaml")


def frames(start, count, seed=1):
    rng = np.random.default_rng(seed)
    n = len(LAYOUT.fields)
    return [(start + i, rng.normal(size=n)) for i in range(count)]


def stamp(counter):
    return 1_000_000_000 + counter * 20_000_000          # 50 Hz sample times, ns


def test_window_opens_with_the_first_frame_sampled_after_its_time_and_holds_count_frames():
    window = window_module.Window("accel", count=5)
    stream = frames(100, 20)
    for counter, values in stream[:4]:
        assert not window.add(counter, values, stamp(counter))     # not armed: ignored
    # Armed late (frames arrive late): frames sampled before the opening time are not taken, whenever they come.
    window.arm(stamp(107) - 1)
    done = [window.add(c, v, stamp(c)) for c, v in stream[4:]]
    assert window.first_counter == 107 and window.last_counter == 111
    assert [c for c, _ in window.frames] == list(range(107, 112)) and window.stamps == [stamp(c) for c in range(107, 112)]
    assert done.index(True) == 111 - 104 and window.complete


def test_a_lost_frame_inside_the_window_shortens_it_and_a_gap_past_the_end_closes_it():
    window = window_module.Window("gyro", count=5)
    window.arm(0)
    stream = frames(0, 10)
    for c, v in stream[:2] + stream[3:4] + stream[8:]:
        window.add(c, v, stamp(c))
    assert [c for c, _ in window.frames] == [0, 1, 3] and window.complete


def test_evaluate_gives_the_solvers_window_average_of_each_triad_with_offset_and_temperature():
    window = window_module.Window("gyro", count=50)
    window.arm(0)
    stream = frames(7, 60)
    for c, v in stream:
        window.add(c, v, stamp(c))
    triads = window_module.triads_of(LAYOUT, "gyro")
    offsets = {"gyro_lo": np.array([0.1, -0.2, 0.3])}
    spec = window_module.window_spec(4, "gyro", window, LAYOUT.rate_hz, triads,
                                     references={t.name: [0, 0, 10] for t in triads}, offsets=offsets,
                                     pose=(0, 0), speed=(10, 0), force=(0, 0, 1))
    spec = yaml.safe_load(window_module.dump_spec(spec))     # as the bag carries it
    results = window_module.evaluate(spec, stream, LAYOUT)
    assert [o.triad for o in results] == ["gyro_lo", "gyro_hi"]
    data = np.array([v for _, v in stream[:50]])
    lo = LAYOUT.triads["gyro_lo"]
    expected = obs_module.observation_from_window(4, "gyro", "gyro_lo", [0, 0, 10],
                                                  data[:, list(lo.indices)] - offsets["gyro_lo"], LAYOUT.rate_hz)
    np.testing.assert_array_equal(results[0].raw, expected.raw)
    np.testing.assert_array_equal(results[0].sem, expected.sem)
    assert results[0].samples == 50 and results[0].duration_s == pytest.approx(1.0)
    temps = [LAYOUT.field(f"gyro{k}.temp").index for k in (1, 2, 4)]
    assert results[0].temperature == pytest.approx(data[:, temps].mean())
    assert results[1].raw == pytest.approx(data[:, list(LAYOUT.triads["gyro_hi"].indices)].mean(axis=0))


def test_a_static_window_of_a_gyro_at_rest_procedure_gives_accel_and_gyro_observations():
    window = window_module.Window("accel", count=40)
    window.arm(0)
    stream = frames(0, 40)
    for c, v in stream:
        window.add(c, v, stamp(c))
    accel, gyros = window_module.triads_of(LAYOUT, "accel"), window_module.triads_of(LAYOUT, "gyro")
    earth = [0.0028, 0.0, 0.0032]
    references = {t.name: [0, 0, 1] for t in accel} | {t.name: earth for t in gyros}
    offsets = {"gyro_lo": np.array([0.1, -0.2, 0.3])}
    spec = window_module.window_spec(3, "accel", window, LAYOUT.rate_hz, accel + gyros, references=references,
                                     offsets=offsets, pose=(0, 0), speed=(0, 0), force=(0, 0, 1))
    results = window_module.evaluate(yaml.safe_load(window_module.dump_spec(spec)), stream, LAYOUT)
    kinds = {o.triad: o.kind for o in results}
    assert kinds == {t.name: "accel" for t in accel} | {t.name: "gyro" for t in gyros}
    data = np.array([v for _, v in stream])
    lo = next(o for o in results if o.triad == "gyro_lo")
    np.testing.assert_allclose(lo.raw, data[:, list(LAYOUT.triads["gyro_lo"].indices)].mean(0) - offsets["gyro_lo"])
    np.testing.assert_array_equal(lo.reference, earth)
    np.testing.assert_array_equal(lo.force, [0, 0, 1])      # gravity: the g-sensitivity's input
    assert all(o.force is None for o in results if o.kind == "accel")


def test_offset_window_gives_the_bias_beyond_the_earth_rate():
    window = window_module.Window("offset", count=10)
    window.arm(0)
    stream = frames(0, 10)
    for c, v in stream:
        window.add(c, v, stamp(c))
    triads = window_module.triads_of(LAYOUT, "offset")
    earth = np.array([0.0, 0.001, 0.003])
    spec = window_module.window_spec(2, "offset", window, LAYOUT.rate_hz, triads,
                                     references={t.name: earth for t in triads})
    offsets = window_module.evaluate(spec, stream, LAYOUT)
    data = np.array([v for _, v in stream])
    np.testing.assert_allclose(offsets["gyro_hi"], data[:, list(LAYOUT.triads["gyro_hi"].indices)].mean(0) - earth)


def test_a_window_without_frames_is_an_error_naming_the_step():
    spec = {"step": 9, "kind": "accel", "first_counter": 5, "last_counter": 9, "rate_hz": 50, "triads": {}}
    with pytest.raises(obs_module.ObservationError, match="step 9"):
        window_module.evaluate(spec, frames(100, 3), LAYOUT)


def test_frames_are_put_in_layout_order_by_field_name_and_an_unlogged_triad_field_is_named():
    order = window_module.FieldOrder(LAYOUT)
    names = [f.name for f in LAYOUT.fields]
    values = np.arange(len(names), dtype=float)
    shuffled = list(reversed(names))[:-1]                    # reversed, and the first layout field not logged
    row = order(shuffled, [values[names.index(n)] for n in shuffled])
    assert np.isnan(row[0]) and np.array_equal(row[1:], values[1:])
    with pytest.raises(ValueError, match="3 values for 2 field names"):
        order(["a", "b"], [1.0, 2.0, 3.0])
    window = window_module.Window("gyro", count=3)
    window.arm(0)
    for counter in range(3):
        window.add(counter, row, stamp(counter))
    triads = window_module.triads_of(LAYOUT, "gyro")
    spec = window_module.window_spec(5, "gyro", window, 50, triads, references={t.name: [0, 0, 1] for t in triads})
    with pytest.raises(obs_module.ObservationError, match="step 5: triad gyro_lo: field gyro1.rate is not in"):
        window_module.evaluate(spec, window.frames, LAYOUT)
