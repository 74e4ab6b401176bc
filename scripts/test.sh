#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH" MPLBACKEND=Agg
# one pytest worker per core (pytest-xdist): the tests share only content-addressed build caches
exec .venv/bin/python -m pytest -q -n "${WNCS_TEST_JOBS:-auto}" "$@"
