#!/usr/bin/env bash
# Stress: the whole suite (./test.sh) RUNS times (default 3) while BURNERS (default 2)
# CPU-bound processes run beside it, as on a busy 2-core CI machine. Prints pass/fail and
# the wall time of each run; exits 0 only when every run passed. The burners are ended on
# any exit (trap), also on Ctrl-C. Logs: $STRESS_LOG_DIR (default a new temporary dir).
#
#   bench/stress_suite.sh            # 3 runs, 2 burners
#   RUNS=1 BURNERS=2 bench/stress_suite.sh
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

runs="${RUNS:-3}"
burners="${BURNERS:-2}"
case "$runs$burners" in *[!0-9]*) echo "stress_suite: RUNS and BURNERS must be integers" >&2; exit 2 ;; esac
log_dir="${STRESS_LOG_DIR:-$(mktemp -d "${TMPDIR:-/tmp}/drillstring_twin-stress.XXXXXX")}"
mkdir -p "$log_dir"

burner_pids=()
suite_pid=""
stop_burners() {
    local pid
    for pid in "${burner_pids[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${burner_pids[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    burner_pids=()
}
stop_all() {
    # the suite runs in its own process group (setsid): end it with everything it started
    if [ -n "$suite_pid" ]; then
        kill -TERM -- "-$suite_pid" 2>/dev/null || kill -TERM "$suite_pid" 2>/dev/null || true
        wait "$suite_pid" 2>/dev/null || true
        suite_pid=""
    fi
    stop_burners
}
trap stop_all EXIT
trap 'stop_all; exit 130' INT
trap 'stop_all; exit 143' TERM

for _ in $(seq "$burners"); do
    python3 -c 'while True: pass' &
    burner_pids+=("$!")
done
echo "stress_suite: $burners CPU burners (pids ${burner_pids[*]}), $runs runs of ./test.sh; logs in $log_dir"
uptime

passed=0
results=()
for run in $(seq "$runs"); do
    log="$log_dir/run$run.log"
    start=$SECONDS
    # In the background and waited for, so that Ctrl-C or SIGTERM stop the run at once.
    if command -v setsid >/dev/null 2>&1; then
        setsid ./test.sh >"$log" 2>&1 </dev/null &
    else
        ./test.sh >"$log" 2>&1 </dev/null &
    fi
    suite_pid=$!
    wait "$suite_pid"
    status=$?
    suite_pid=""
    took=$((SECONDS - start))
    summary="$(grep -E '^(=+ )?[0-9]+ (passed|failed)' "$log" | tail -1)"
    if [ "$status" -eq 0 ]; then
        passed=$((passed + 1))
        verdict=PASS
    else
        verdict="FAIL (exit $status)"
    fi
    results+=("run $run: $verdict in ${took} s: ${summary:-no pytest summary, see $log}")
    echo "${results[-1]}"
done
stop_burners
echo "stress_suite: $passed of $runs runs passed"
[ "$passed" -eq "$runs" ]
