#!/usr/bin/env bash
# Sets up (see setup.sh) and runs the main job: one CLUE episode in a generated house
# with the default simulated perception, on the CPU. Extra arguments go to
# `clue-drake episode run` (e.g. --target bed --seed 3 --record out/episode.html).
# Without a display it runs under Xvfb, for Drake's GL renderer (with-display.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec bash scripts/with-display.sh .venv/bin/clue-drake episode run --scenario diagrams/clue.yaml --json "$@"
