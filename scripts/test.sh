#!/usr/bin/env bash
# The test command of README.md, and what .ci/run calls: on a fresh machine it sets up
# everything the tests need (a virtual environment with pamarm and its test extras), then
# runs ruff and the whole pytest suite. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."

python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[test]"

.venv/bin/ruff check .
.venv/bin/python -m pytest "$@"
