"""Run every (episode, method) pair, in parallel, resumable.

Each finished pair is appended to ``results.jsonl`` as one JSON line with a single
atomic append, so a killed run loses at most the pairs in flight and a restart skips
every pair already on file, except those whose row is an ``error``: they run again, and
the rerun's row supersedes the error (the file is append-only; the last row of a pair
counts). One benchmark at a time writes a folder: ``benchmark.lock`` names its holder.
Work spreads over local processes, or over a Ray cluster when given ``ray_address``
(the ``cluster`` extra).
"""

from __future__ import annotations

import datetime
import fcntl
import json
import multiprocessing
import os
import socket
import sys
import time
from contextlib import contextmanager
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from clue_drake.eval.episodes import EpisodeSpec
from clue_drake.util.io import atomic_append_line

RESULTS_FILE = "results.jsonl"
LOCK_FILE = "benchmark.lock"


def pair_key(episode_id: str, method: str) -> str:
    return f"{episode_id}|{method}"


# What the report and resume read from every row, with what each must hold.
_ROW_FIELDS = {
    "episode_id": (lambda v: isinstance(v, str), "a string"),
    "method": (lambda v: isinstance(v, str), "a string"),
    "target": (lambda v: isinstance(v, str), "a string"),
    "success": (lambda v: v in (0, 1) and not isinstance(v, bool), "0 or 1"),
    "spl": (lambda v: _number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "soft_spl": (lambda v: _number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "distance_to_goal": (lambda v: _number(v) and v >= 0, "a number >= 0"),
    "steps": (lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
              "an integer >= 0"),
    "end_reason": (lambda v: isinstance(v, str), "a string"),
}


def _number(v) -> bool:
    # NaN fails every comparison the checks make; inf is a legal distance (unreachable).
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_row(row, path: Path, line_no: int) -> None:
    if not isinstance(row, dict):
        raise ValueError(f"{path}: line {line_no}: expected a result row (a JSON object)")
    for name, (ok, expected) in _ROW_FIELDS.items():
        if name not in row:
            raise ValueError(f"{path}: line {line_no}: field {name!r} missing: "
                             "not a clue-drake result row")
        if not ok(row[name]):
            raise ValueError(f"{path}: line {line_no}: {name}: expected {expected}, "
                             f"got {row[name]!r}")


def is_error(row: dict) -> bool:
    return row.get("end_reason") == "error"


def read_results(out_dir) -> list[dict]:
    """The last row of each pair in the results file (an ``error`` row superseded by its
    rerun), in file order; a torn last line (a killed writer on a filesystem without
    atomic appends) is ignored and that pair reruns. A row that is not a result row is
    an error naming the line and field."""
    path = Path(out_dir) / RESULTS_FILE
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read results: {e}") from e
    rows = {}
    for line_no, line in enumerate(text.splitlines(), 1):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        _check_row(row, path, line_no)
        key = pair_key(row["episode_id"], row["method"])
        rows.pop(key, None)  # re-inserted last: file order of each pair's latest row
        rows[key] = row
    return list(rows.values())


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError, TypeError):
        return False
    return True


@contextmanager
def results_lock(out_dir):
    """Holds ``out_dir/benchmark.lock`` (an flock, so the kernel frees it when its holder
    dies) and writes the holder's pid, host and start time into it; a second benchmark
    on the same folder fails naming the holder. A lock file left non-empty by a holder
    that is gone is taken over with a notice on stderr."""
    path = Path(out_dir) / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = path.read_text(errors="replace").strip() or "unknown holder"
            raise ValueError(f"{path}: another benchmark is writing {out_dir} ({holder}); "
                             "wait for it to finish or choose another --out") from None
        previous = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        if previous:
            try:
                pid = json.loads(previous).get("pid")
            except (json.JSONDecodeError, AttributeError):
                pid = None
            state = "still running, but not holding it" if _pid_alive(pid) else "no longer running"
            print(f"clue-drake: notice: {path}: taking over the lock of {previous} ({state})",
                  file=sys.stderr)
        holder = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                             "started": datetime.datetime.now(datetime.timezone.utc)
                             .isoformat(timespec="seconds")})
        os.ftruncate(fd, 0)
        os.pwrite(fd, holder.encode(), 0)
        yield
        # Emptied, never removed: a waiting opener of a removed file would lock a
        # different inode than the next benchmark's.
        os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the flock


def drop_torn_tail(path) -> None:
    """Cuts a last line without its newline (a writer killed mid-write on a filesystem
    without atomic appends), so the next append starts on a line of its own."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def _run_pair(episode: dict, method: str, scenario_path: str | None) -> dict:
    from clue_drake.sim.episode import run_benchmark_pair

    return run_benchmark_pair(EpisodeSpec(**episode), method, scenario_path)


def _timed_pair(episode: dict, method: str, scenario_path: str | None) -> dict:
    t0 = time.perf_counter()
    row = _run_pair(episode, method, scenario_path)
    row["run_s"] = round(time.perf_counter() - t0, 3)  # the pair's time in its worker
    return row


def throughput(run_s: list[float], wall_s: float, workers: int) -> dict:
    """Runs per hour of one benchmark invocation, and its parallel efficiency: the
    pairs' own times (``run_s``) over ``workers`` x the wall time, 1.0 when no worker
    ever waits. It does not see pairs slowing each other down on shared cores: for
    that, compare ``runs_per_hour`` at 1 and N workers on the same pairs."""
    busy = workers * wall_s
    return {"runs_per_hour": round(3600 * len(run_s) / wall_s, 1) if wall_s > 0 else 0.0,
            "mean_run_s": round(sum(run_s) / len(run_s), 2) if run_s else 0.0,
            "parallel_efficiency": round(sum(run_s) / busy, 3) if busy > 0 else 0.0}


def throughput_note(summary: dict) -> str:
    """The report's line on how fast the last invocation ran."""
    t = summary["throughput"]
    where = f"Ray at {summary['ray_address']}" if summary["ray_address"] else f"{summary['workers']} worker(s)"
    return (f"Last run: {summary['pairs_run']} pairs on {where} in {summary['wall_time_s']} s: "
            f"{t['runs_per_hour']} runs per hour, {t['mean_run_s']} s per pair, parallel "
            f"efficiency {t['parallel_efficiency']} (pair time / workers x wall time).")


def run_benchmark(episodes: list[EpisodeSpec], methods: list[str], out_dir, *, workers: int = 1,
                  scenario_path: str | None = None, ray_address: str | None = None,
                  progress: bool = True) -> dict:
    """Runs the pairs not yet done in ``out_dir/results.jsonl`` (no row, or an error
    row); returns counts and time."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with results_lock(out_dir):
        return _run_locked(episodes, methods, out_dir, workers=workers,
                           scenario_path=scenario_path, ray_address=ray_address,
                           progress=progress)


def _run_locked(episodes, methods, out_dir, *, workers, scenario_path, ray_address, progress):
    results_path = out_dir / RESULTS_FILE
    drop_torn_tail(results_path)
    done = {pair_key(r["episode_id"], r["method"]) for r in read_results(out_dir)
            if not is_error(r)}
    todo = [(e, m) for e in episodes for m in methods if pair_key(e.episode_id, m) not in done]
    t0 = time.time()

    run_s = []

    def record(row):
        atomic_append_line(results_path, json.dumps(row, sort_keys=True))
        run_s.append(row["run_s"])

    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc="episodes", unit="pair", disable=not progress)
    if ray_address:
        workers = _run_on_ray(todo, scenario_path, ray_address, record, bar)
    elif workers <= 1:
        for e, m in todo:
            record(_timed_pair(e.__dict__, m, scenario_path))
            bar.update()
    else:
        # spawn: each worker starts clean (no forked VTK/EGL or Meshcat state).
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = [pool.submit(_timed_pair, e.__dict__, m, scenario_path) for e, m in todo]
            for f in as_completed(futures):
                record(f.result())
                bar.update()
    bar.close()
    total = len(episodes) * len(methods)
    wanted = {pair_key(e.episode_id, m) for e in episodes for m in methods}
    failed = sum(1 for r in read_results(out_dir)
                 if is_error(r) and pair_key(r["episode_id"], r["method"]) in wanted)
    wall = time.time() - t0
    return {"pairs_total": total, "pairs_skipped": total - len(todo),
            "pairs_run": len(todo), "pairs_failed": failed, "wall_time_s": round(wall, 2),
            "workers": workers, "ray_address": ray_address or "",
            "throughput": throughput(run_s, wall, workers)}


def _run_on_ray(todo, scenario_path, address, record, bar) -> int:
    """Runs the pairs as Ray tasks; returns the cluster's CPUs (its workers)."""
    try:
        import ray
    except ImportError as e:
        raise RuntimeError("--ray needs Ray: pip install 'clue_drake[cluster]'") from e
    ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(_timed_pair)  # one CPU per pair, Ray's default
    pending = [remote.remote(e.__dict__, m, scenario_path) for e, m in todo]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        record(ray.get(ready[0]))  # rows are written here, by the driver, as locally
        bar.update()
    return max(int(ray.cluster_resources().get("CPU", 1)), 1)
