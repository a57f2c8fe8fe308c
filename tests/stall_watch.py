"""A pytest plugin (pytest.ini: -p stall_watch): reports when the test process itself stopped running.

The emulators of the table and the sensor unit serve their pseudo-terminals from threads of the test
process; a node's read time-out (1 s in the table tests) then also measures how long this process went
without running a thread. A ticker thread sleeps 20 ms at a time; when it comes back LIMIT_S late, the
process (a thread holding the GIL, a garbage collection, or the machine) stalled, and the ticker takes every
thread's stack at once (sys._current_frames: where they are just after it; a thread that spins is still in
its loop). Not faulthandler's dump_traceback_later, which would catch them during the stall: it reads the
frames of running threads without the GIL, and the suite crashed with a segmentation fault three times with it.
The session's summary lists the stalls, longest first, with the test they fell in and those stacks, so a
time-out in CI comes with what the process was doing instead of answering. A test that stalls the
process on purpose says so with @pytest.mark.stalls("why"); its stalls are counted apart.
"""

import os
import sys
import threading
import time
import traceback

LIMIT_S = 0.5
TICK_S = 0.02
SHOWN = 5              # stalls printed with their stacks
STACK_LINES = 60       # lines of stacks printed per stall


class StallWatch:
    """The session's is the plugin's, see watch()."""

    def __init__(self, limit_s=LIMIT_S):
        self.limit_s = limit_s
        self.test = "(between tests)"
        self.expected = False   # the current test is marked stalls
        self.stalls = []   # (seconds, test, load average, stacks, expected: in a test marked stalls)
        self.threads = (0, "")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="stall-watch", daemon=True)

    def start(self):
        self._thread.start()

    def stop(self):
        self._stop.set()
        self._thread.join(2.0)

    def at_test(self, nodeid, expected=False):
        self.test, self.expected = nodeid, expected
        count = threading.active_count()
        if count > self.threads[0]:
            self.threads = (count, nodeid)

    def between_tests(self):
        self.test, self.expected = "(between tests)", False

    def _run(self):
        while not self._stop.is_set():
            start = time.monotonic()
            self._stop.wait(TICK_S)
            late = time.monotonic() - start - TICK_S
            if late >= self.limit_s:
                stacks = _stacks()
                self.stalls.append((late, self.test, os.getloadavg()[0], stacks, self.expected))

    def summary(self):
        unexpected = [stall for stall in self.stalls if not stall[4]]
        lines = [f"stall_watch: the test process stopped running for {self.limit_s} s or longer "
                 f"{len(unexpected)} time(s); most threads at a test's start: {self.threads[0]} ({self.threads[1]})"]
        for late, test, load, stacks, _ in sorted(unexpected, reverse=True)[:SHOWN]:
            lines.append(f"  {late:.2f} s in {test} (load {load:.1f}); the threads' stacks just after it:")
            lines += ["    " + line for line in stacks.splitlines()[:STACK_LINES]]
        expected = [stall for stall in self.stalls if stall[4]]
        if expected:
            tests = sorted({stall[1] for stall in expected})
            lines.append(f"  and {len(expected)} in tests that stall on purpose: {', '.join(tests)}")
        return lines


def _stacks():
    names = {thread.ident: thread.name for thread in threading.enumerate()}
    me = threading.get_ident()
    lines = []
    for ident, frame in sys._current_frames().items():
        if ident == me:
            continue
        lines.append(f"thread {names.get(ident, ident)}:")
        lines += [line.rstrip() for line in traceback.format_stack(frame)[-8:]]
    return "\n".join(lines)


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
