#!/usr/bin/env bash
# The main job: the simulator, the advisor, the recorder and the default scenario
# (config/scenarios/default.yaml) as ROS 2 processes, about a minute of wall time (under
# one core of CPU: bench/bench_main_job.py); prints the regimes the twin passed through,
# writes out/scenario_summary.json and records and plots the run (out/run_<date>_<time>).
# Extra arguments go to the main job (python -m drillstring_twin.nodes.main_job --help),
# e.g. --scenario wob_steps.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
# shellcheck source=scripts/bootstrap.sh
source scripts/bootstrap.sh

mkdir -p out
exec python -P -m drillstring_twin.nodes.main_job --summary-json out/scenario_summary.json "$@"
