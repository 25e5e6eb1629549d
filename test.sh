#!/usr/bin/env bash
# The tests: lint, type check, then pytest against the INSTALLED package.
# Extra arguments are passed on to pytest.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
# shellcheck source=scripts/bootstrap.sh
source scripts/bootstrap.sh

echo "== ruff check ."
ruff check .
echo "== mypy drillstring_twin"
mypy drillstring_twin
echo "== pytest -q test $*"
# .venv/bin/pytest, not `python -m pytest`: the source tree is then not on sys.path and
# the tests import the package that bootstrap installed.
status=0
"$VIRTUAL_ENV/bin/pytest" -q test "$@" || status=$?
if [ "$status" -eq 5 ]; then
    echo "test.sh: pytest collected no tests; that is a failure" >&2
    exit 1
fi
exit "$status"
