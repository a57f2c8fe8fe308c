"""A pytest plugin for finding DDS participants a test leaves in the test process (not on by default).

Fast DDS runs one event thread (dds.ev.N) for each participant; after each test this prints how many
there are whenever the number changed. A participant left alive checks the liveliness of every later
test's nodes (one side of the Fast DDS deadlock, autocal_core/dds.py) until a garbage collection frees it.
    ./run_tests -q -s -p participant_count [tests...]
"""

import os


def participants():
    """The DDS participants of this process (its dds.ev.* threads)."""
    count = 0
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/comm") as comm:
                count += comm.read().startswith("dds.ev")
        except OSError:   # a thread that ended meanwhile
            pass
    return count


_last = [0]


def pytest_runtest_logfinish(nodeid, location):
    now = participants()
    if now != _last[0]:
        print(f"\nparticipant_count: {now} DDS participant(s) in the test process after {nodeid}", flush=True)
        _last[0] = now
