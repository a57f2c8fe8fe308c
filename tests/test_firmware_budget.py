"""The firmware core's per-tick work stays under 5 % of the 2 ms tick (callgrind instruction counts)."""

import importlib.util
import pathlib

# The benchmark's module by its path: bench/ on sys.path would shadow packages by its files' names
# (bench/imu_noise.py, bench/operator_console.py) for every test collected after this one.
_spec = importlib.util.spec_from_file_location(
    "firmware_callgrind", pathlib.Path(__file__).resolve().parents[1] / "bench" / "firmware_callgrind.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_four_modules_read_filtered_compensated_fit_the_budget():
    tick, driver, process, ticks = bench.measure(frames=50, comp="after", cutoff=5.0)
    assert ticks == 500
    # Both parts did real work (the measurement is not of an empty loop).
    assert driver > 500 and process > 500
    budget = 0.05 * bench.ASSUMED_INSTRUCTIONS_PER_S * bench.TICK_S
    # Even at 3 cycles per instruction on the A8 the core must fit 5 % of the tick.
    assert 3 * tick < budget, f"{tick:.0f} instructions per tick"
