#!/usr/bin/env bash
# The tests: lint, type check, then pytest against the INSTALLED package, with line
# coverage of drillstring_twin (configuration: .coveragerc; README "Coverage").
# Extra arguments are passed on to pytest; the coverage floor (fail_under in .coveragerc)
# is enforced only for the whole suite, i.e. when no arguments are given.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
# shellcheck source=scripts/bootstrap.sh
source scripts/bootstrap.sh

echo "== ruff check ."
ruff check .
echo "== mypy drillstring_twin"
mypy drillstring_twin
echo "== pytest -q test $* (with coverage)"
# One data file per process (parallel = true), absolute so that subprocesses started in
# other directories write here too; pytest-cov combines them after the run.
export COVERAGE_FILE="$PWD/.coverage"
rm -f -- .coverage .coverage.*
coverage_floor=()
if [ "$#" -gt 0 ]; then
    coverage_floor=(--cov-fail-under=0)  # a partial run covers only part of the package
fi
# .venv/bin/pytest, not `python -m pytest`: the source tree is then not on sys.path and
# the tests import the package that bootstrap installed.
status=0
# Two worker processes (pytest-xdist), one per core: much of the suite waits on ROS
# messages, subprocesses and sockets (10:48 -> 7:15 of wall time). Each test module claims
# its own ROS_DOMAIN_ID (test/conftest.py), so the workers never see each other's nodes.
# `./test.sh -n 0` runs everything in one process.
"$VIRTUAL_ENV/bin/pytest" -q test -n 2 --cov --cov-config=.coveragerc --cov-report=term-missing \
    "${coverage_floor[@]}" "$@" || status=$?
if [ "$status" -eq 5 ]; then
    echo "test.sh: pytest collected no tests; that is a failure" >&2
    exit 1
fi
exit "$status"
