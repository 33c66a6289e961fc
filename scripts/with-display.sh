#!/usr/bin/env bash
# Runs the command given with an X display, which Drake's RenderEngineGl needs: the one
# in DISPLAY, or else a private Xvfb for the command's lifetime through Debian's
# xvfb-run (-a: a free display number; a 24-bit screen so GLX has RGB visuals).
# Without xvfb-run the command runs as it is and clue-drake renders with VTK.
set -euo pipefail
if [ -n "${DISPLAY:-}" ] || ! command -v xvfb-run >/dev/null; then exec "$@"; fi
exec xvfb-run -a -s "-screen 0 1280x1024x24" "$@"
