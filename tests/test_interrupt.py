"""Ctrl-C on `clue-drake benchmark`, as a user presses it, or SIGTERM (`kill PID`): one
line saying how many pairs finished and that a rerun resumes, exit 128 + the signal, the
lock released, every finished pair on file, no worker left running (serial and with
worker processes)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clue_drake.eval import benchmark


@pytest.mark.parametrize(("workers", "stop"), [(1, signal.SIGINT), (2, signal.SIGINT), (2, signal.SIGTERM)])
def test_ctrl_c_or_kill_is_one_line_and_exit_128_plus_the_signal(tmp_path, workers, stop):
    episodes = tmp_path / "episodes.json"
    # Starts on the floor of houses 0 and 1 (from benchmarks/episodes_120.json): every
    # pair drives, none ends at once as an error.
    starts = [[7.125, 4.575, -0.8137], [3.525, 1.175, 2.0477]]
    episodes.write_text(json.dumps({"version": 1, "episodes": [
        {"episode_id": f"e{i}", "house_seed": i, "target": "bed", "start": start,
         "seed": i, "start_distance": 4.0} for i, start in enumerate(starts)]}))
    scenario = tmp_path / "s.yaml"
    scenario.write_text("method: clue\nmax_steps: 400\n")  # long enough to be interrupted
    out = tmp_path / "bench"
    proc = subprocess.Popen(
        [sys.executable, "-m", "clue_drake.cli", "benchmark", "--episodes", str(episodes),
         "--methods", "clue,vlfm", "--scenario", str(scenario), "--out", str(out),
         "--workers", str(workers), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # A shell's background job inherits SIGINT ignored, and Python then never raises
        # KeyboardInterrupt: give the child the default, as a terminal would.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # Once the pairs run (the lock names its holder), as a user would.
    deadline = time.time() + 120
    while not (out / benchmark.LOCK_FILE).is_file() or not (out / benchmark.LOCK_FILE).read_text():
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.2)
    time.sleep(3)
    while True:  # the pool's workers (and multiprocessing's tracker), however slow to start
        children = [int(c) for c in Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()]
        if workers == 1 or len(children) >= workers:
            break
        assert proc.poll() is None and time.time() < deadline + 60
        time.sleep(0.2)
    os.kill(proc.pid, stop)  # Ctrl-C, or `kill PID` for a run in the background
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + stop, stderr
    deadline = time.time() + 10
    while (running := [c for c in children if _running(c)]) and time.time() < deadline:
        time.sleep(0.1)
    assert not running, f"worker processes {running} outlived the run"
    assert stdout == ""
    # Without an X display each process says once that it renders with VTK instead.
    lines = [line for line in stderr.strip().splitlines() if "RenderEngineGl cannot start" not in line]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    on_file = len(benchmark.read_results(out))
    assert lines[0] == (f"clue-drake: interrupted: {on_file} of the 4 pairs to run finished "
                        f"({on_file} of 4 on file); run the same command again to resume")
    assert on_file < 4
    assert (out / benchmark.LOCK_FILE).read_text() == ""


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
