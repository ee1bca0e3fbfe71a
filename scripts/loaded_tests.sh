#!/usr/bin/env bash
# Run the test suite with the cores deliberately busy (issue 21, point 5): SNAKE_MJ_LOAD CPU-bound
# processes (default 2, one per core of the 2-core CI machine) spin beside pytest for the whole run, so
# that a test that depends on how fast the machine is fails here rather than on a loaded machine later.
#
#   scripts/loaded_tests.sh                       # the default suite, loaded
#   scripts/loaded_tests.sh -m processes          # the tests that start, signal or wait on processes
#   scripts/loaded_tests.sh -m "processes and not slow" -x
#   SNAKE_MJ_LOAD=4 scripts/loaded_tests.sh tests/test_cli.py
#
# Every argument goes to `python -m pytest` (a -m replaces the default `-m 'not slow'`). The busy
# processes are ended by their pids when pytest ends, however it ends; the exit status is pytest's.
set -u
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python}
n=${SNAKE_MJ_LOAD:-2}
pids=()
cleanup() {
    for pid in "${pids[@]}"; do
        kill "$pid" 2>/dev/null
    done
    for pid in "${pids[@]}"; do
        wait "$pid" 2>/dev/null
    done
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
for ((i = 0; i < n; i++)); do
    "$PYTHON" -c "while True: pass" &
    pids+=("$!")
done
echo "loaded_tests.sh: $n CPU-bound processes beside pytest (pids ${pids[*]})" >&2
"$PYTHON" -m pytest -p no:cacheprovider "$@"
