"""The calibration store's figures: one calibration's write, a unit's history and an export at a date among
many records, and two writer processes at once (SQLite file, or a store given with --store).

    python bench/store_figures.py [--records 1000] [--store URL]
"""

import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
RUN = ROOT / "bags" / "sim_short_run"

WRITER = """
import sys, time, copy
from autocal_store import runs
from autocal_store.store import Store
store = Store(sys.argv[1]); base = runs.calibration_record(sys.argv[2]); n = int(sys.argv[4])
t0 = time.perf_counter()
for i in range(n):
    r = copy.copy(base); r.run = f"{sys.argv[3]}-{i}"; r.unit = f"W{i % 5}"
    store.add(r)
print(time.perf_counter() - t0)
"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=1000, help="calibrations of one unit in the store")
    parser.add_argument("--store", help="store URL (default: an SQLite file in a scratch directory)")
    args = parser.parse_args()
    from autocal_store import export, history, runs
    from autocal_store.store import Store
    scratch = pathlib.Path(tempfile.mkdtemp(prefix="autocal-bench-store-"))
    try:
        where = args.store or str(scratch / "store.sqlite")
        store = Store(where)
        base = runs.calibration_record(RUN)
        times = []
        for i in range(args.records):
            base.run, base.time = f"run-{i:05d}", f"2026-01-01T00:00:00Z"
            base.time = f"2026-{1 + i * 11 // args.records:02d}-{1 + i % 28:02d}T{i % 24:02d}:00:00Z"
            t0 = time.perf_counter()
            store.add(base)
            times.append(time.perf_counter() - t0)
        times.sort()
        print(f"write of one six-triad calibration (full document): median {times[len(times) // 2] * 1e3:.1f} ms, "
              f"p99 {times[int(len(times) * 0.99)] * 1e3:.1f} ms ({args.records} records)")
        t0 = time.perf_counter()
        lines = [history.line(e) for e in history.history(store.records("sim", with_document=False))]
        print(f"history of a unit with {len(lines)} calibrations: {time.perf_counter() - t0:.2f} s")
        t0 = time.perf_counter()
        record = store.calibration_at("sim", "2026-06-15T00:00:00Z")
        export.export(record, "kalibr")
        print(f"export --at a date (kalibr) among {args.records} calibrations: {(time.perf_counter() - t0) * 1e3:.0f} ms")
        store.close()
        each = 100
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", WRITER, where, str(RUN), name, str(each)],
                                  stdout=subprocess.PIPE, text=True) for name in ("a", "b")]
        outs = [p.communicate()[0] for p in procs]
        wall = time.perf_counter() - t0
        with Store(where) as store:
            stored = sum(store.count(f"W{i}") for i in range(5))
        print(f"two writer processes at once, {each} calibrations each: {stored} of {2 * each} stored, "
              f"{wall:.1f} s wall ({', '.join(f'{float(o):.1f} s' for o in outs)} of writing)")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
