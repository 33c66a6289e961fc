#!/usr/bin/env bash
# Sets up (see setup.sh), lints with ruff and runs the whole test suite, under Xvfb when
# there is no display, so the tests render with Drake's GL renderer as the main job does.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PYTHONHASHSEED=0 MPLBACKEND=Agg HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
# Lint first (rules in pyproject.toml [tool.ruff]): a finding fails the run in seconds.
echo "[test] ruff check"
.venv/bin/ruff check --no-cache .
# pytest exits 5 when it collects nothing: that is a broken suite, not a pass.
set +e
bash scripts/with-display.sh .venv/bin/python -m pytest -q -ra "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then echo "[test] pytest collected no tests: failing"; exit 1; fi
exit "$rc"
