#!/usr/bin/env bash
# The whole suite N times in a row (default 5) on a loaded machine: a busy loop holds one core
# the whole time, so races that a quiet machine hides show up (--no-load: without it, as CI runs).
# Stops at the first failing round and prints how many rounds passed in a row. Extra arguments go
# to ./run_tests (pytest).
#   tools/soak_tests.sh [-n ROUNDS] [--no-load] [pytest args...]
set -uo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
rounds=5
if [ "${1:-}" = "-n" ]; then rounds=$2; shift 2; fi
busy=1
if [ "${1:-}" = "--no-load" ]; then busy=0; shift; fi
cd "$root"
bash tools/bootstrap.sh || exit 1
logs=$(mktemp -d /tmp/autocal-soak-tests.XXXXXX)
# The load: one core busy for as long as the soak runs (ended by its pid on every exit).
load=
if [ "$busy" = 1 ]; then
    python3 -c 'while True: pass' &
    load=$!
    trap 'kill "$load" 2>/dev/null; wait "$load" 2>/dev/null' EXIT
fi
passed=0
for ((round = 1; round <= rounds; round++)); do
    start=$(date +%s)
    if ./run_tests -q "$@" >"$logs/round$round.log" 2>&1; then
        passed=$((passed + 1))
        echo "soak_tests: round $round/$rounds passed in $(( $(date +%s) - start )) s: $(grep -E '^[0-9]+ passed' "$logs/round$round.log" | tail -1)"
    else
        echo "soak_tests: round $round/$rounds FAILED after $(( $(date +%s) - start )) s; log: $logs/round$round.log"
        grep -E '^(FAILED|ERROR)' "$logs/round$round.log" | head -20
        break
    fi
done
echo "soak_tests: $passed of $rounds rounds passed in a row ($([ "$busy" = 1 ] && echo "one core busy throughout" || echo "nothing beside them")); logs in $logs"
[ "$passed" = "$rounds" ]
