#!/usr/bin/env python3
"""The ESP301 emulator's property test (no line of commands makes the interpreter raise) with many examples.

The suite runs it with 300 examples a run; this runs N (default 4000) with no example database, so each run
draws new lines. Prints the count, or hypothesis's falsifying example and exits 1.
    source tools/env.sh && python tools/fuzz_esp301.py [N]
"""

import importlib.util
import pathlib
import sys

from hypothesis import given, settings

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
_spec = importlib.util.spec_from_file_location("esp301_interpreter_test",
                                               ROOT / "tests" / "test_rig_sim_esp301_interpreter.py")
_test = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_test)


def main(examples):
    check = settings(max_examples=examples, deadline=None, database=None)(
        given(_test._command_lines(), _test.gaps_between_lines())(_test.interpret))
    check()
    print(f"fuzz_esp301: {examples} examples, no line made the interpreter raise")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 4000)
