#!/usr/bin/env bash
# The main job: a default simulation, plotted and summarised under out/.
# Extra arguments are passed on to `drillstring-twin simulate`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
# shellcheck source=scripts/bootstrap.sh
source scripts/bootstrap.sh

mkdir -p out
exec drillstring-twin simulate --n 1 --eps 174.72 --ups 129.42 --t-end 200 --initial rest \
    --plot out/default_run.png --json out/default_run.json "$@"
