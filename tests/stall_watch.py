"""A pytest plugin (pytest.ini: -p stall_watch): reports when the test process itself stopped running.

The emulators of the table and the sensor unit serve their pseudo-terminals from threads of the test
process; a node's read time-out (1 s in the table tests) then also measures how long this process went
without running a thread. A ticker thread sleeps 20 ms at a time; when it comes back LIMIT_S late, the
process (a C call holding the GIL, a garbage collection, or the machine) stalled, and faulthandler, armed
before every sleep, has already written every thread's stack from its own C thread (it needs no GIL).
The session's summary lists the stalls, longest first, with the test they fell in and those stacks, so a
time-out in CI comes with what the process was doing instead of answering. A test that stalls the
process on purpose says so with @pytest.mark.stalls("why"); its stalls are counted apart.
"""

import faulthandler
import os
import tempfile
import threading
import time

LIMIT_S = 0.5
TICK_S = 0.02
SHOWN = 5              # stalls printed with their stacks
STACK_LINES = 60       # lines of stacks printed per stall


class StallWatch:
    """One per process (faulthandler has one timer): the plugin's, see watch()."""

    def __init__(self, limit_s=LIMIT_S):
        self.limit_s = limit_s
        self.test = "(between tests)"
        self.expected = False   # the current test is marked stalls
        self.stalls = []   # (seconds, test, load average, stacks, expected: in a test marked stalls)
        self.threads = (0, "")
        self._dump = tempfile.TemporaryFile()  # faulthandler writes to its descriptor, from its own thread
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="stall-watch", daemon=True)

    def start(self):
        self._thread.start()

    def stop(self):
        self._stop.set()
        self._thread.join(2.0)
        faulthandler.cancel_dump_traceback_later()
        self._dump.close()

    def at_test(self, nodeid, expected=False):
        self.test, self.expected = nodeid, expected
        count = threading.active_count()
        if count > self.threads[0]:
            self.threads = (count, nodeid)

    def between_tests(self):
        self.test, self.expected = "(between tests)", False

    def _run(self):
        while not self._stop.is_set():
            mark = os.lseek(self._dump.fileno(), 0, os.SEEK_END)
            faulthandler.dump_traceback_later(self.limit_s, file=self._dump)
            start = time.monotonic()
            self._stop.wait(TICK_S)
            late = time.monotonic() - start - TICK_S
            faulthandler.cancel_dump_traceback_later()
            if late >= self.limit_s:
                end = os.lseek(self._dump.fileno(), 0, os.SEEK_END)
                stacks = os.pread(self._dump.fileno(), end - mark, mark).decode(errors="replace")
                self.stalls.append((late, self.test, os.getloadavg()[0], stacks, self.expected))

    def summary(self):
        unexpected = [stall for stall in self.stalls if not stall[4]]
        lines = [f"stall_watch: the test process stopped running for {self.limit_s} s or longer "
                 f"{len(unexpected)} time(s); most threads at a test's start: {self.threads[0]} ({self.threads[1]})"]
        for late, test, load, stacks, _ in sorted(unexpected, reverse=True)[:SHOWN]:
            lines.append(f"  {late:.2f} s in {test} (load {load:.1f}); the threads' stacks when it had lasted "
                         f"{self.limit_s} s:")
            lines += ["    " + line for line in stacks.splitlines()[:STACK_LINES]]
        expected = [stall for stall in self.stalls if stall[4]]
        if expected:
            tests = sorted({stall[1] for stall in expected})
            lines.append(f"  and {len(expected)} in tests that stall on purpose: {', '.join(tests)}")
        return lines


_watch = None


def watch():
    """The session's StallWatch (None before pytest configured this plugin)."""
    return _watch


def pytest_configure(config):
    global _watch
    config.addinivalue_line("markers", "stalls(why): the test stalls its own process on purpose")
    _watch = StallWatch()
    _watch.start()


def pytest_runtest_setup(item):
    _watch.at_test(item.nodeid, expected=item.get_closest_marker("stalls") is not None)


def pytest_runtest_logfinish(nodeid, location):
    _watch.between_tests()


def pytest_terminal_summary(terminalreporter):
    for line in _watch.summary():
        terminalreporter.write_line(line)


def pytest_unconfigure(config):
    _watch.stop()
