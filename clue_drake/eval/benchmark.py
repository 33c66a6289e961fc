"""Run every (episode, method) pair, in parallel, resumable.

Each finished pair is appended to ``results.jsonl`` as one JSON line with a single
atomic append, so a killed run loses at most the pairs in flight and a restart skips
every pair already on file, except those whose row is an ``error``: they run again, and
the rerun's row supersedes the error (the file is append-only; the last row of a pair
counts). One benchmark at a time writes a folder: ``benchmark.lock`` names its holder.
Every row carries this run's provenance (``eval/provenance.py``), and a folder holding
rows of another run is refused before anything runs, and so is one rendered with
another engine (a pair whose worker fell back to VTK is an ``error`` row). Ctrl-C ends the run with
:class:`BenchmarkInterrupted`, which says how far it got.
Work spreads over local processes, or over a Ray cluster when given ``ray_address``
(the ``cluster`` extra). A process runs at most :data:`PAIRS_PER_PROCESS` pairs, then a
fresh one takes over: pydrake never frees a diagram holding Python systems, about
100 MB per hm3d pair (docs/cluster.md "Memory").
"""

from __future__ import annotations

import datetime
import fcntl
import json
import multiprocessing
import os
import signal
import socket
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from clue_drake.eval.episodes import EpisodeSpec
from clue_drake.eval.provenance import differences, machine_provenance, run_provenance
from clue_drake.util.io import atomic_append_line, atomic_write_text

RESULTS_FILE = "results.jsonl"
LAST_RUN_FILE = "last_run.json"
"""The summary of the last invocation that ran pairs to the end (not one interrupted),
kept beside the rows so that a report written later (``clue-drake report``) still gives
its throughput."""
LOCK_FILE = "benchmark.lock"
RECORDINGS_DIR = "recordings"
# Pairs one worker process runs before a fresh one replaces it: bounds each worker's
# leaked diagrams to ~1 GB at hm3d size, for ~2 s of start-up per 10 pairs of ~15 s.
PAIRS_PER_PROCESS = 10


def pair_key(episode_id: str, method: str) -> str:
    return f"{episode_id}|{method}"


# What the report and resume read from every row, with what each must hold.
_ROW_FIELDS = {
    "episode_id": (lambda v: isinstance(v, str), "a string"),
    "method": (lambda v: isinstance(v, str), "a string"),
    "target": (lambda v: isinstance(v, str), "a string"),
    "success": (lambda v: v in (0, 1) and not isinstance(v, bool), "0 or 1"),
    "spl": (lambda v: is_number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "soft_spl": (lambda v: is_number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "distance_to_goal": (lambda v: is_number(v) and v >= 0, "a number >= 0"),
    "steps": (lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
              "an integer >= 0"),
    "end_reason": (lambda v: isinstance(v, str), "a string"),
}


def is_number(v) -> bool:
    """A JSON number of a result row (not a bool). NaN fails every comparison the row
    checks make; inf is a legal distance (unreachable)."""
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
    atomic appends) is ignored and that pair reruns, while a whole last row without its
    newline is read. Any other line that is not a result row is an error naming the line
    (and field)."""
    path = Path(out_dir) / RESULTS_FILE
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read results: {e}") from e
    lines = text.split("\n")
    if not _is_json_object(lines[-1]):
        lines.pop()  # "" after the last newline, or a torn last line
    rows = {}
    for line_no, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as e:
            # Only the last line can be torn by a kill; garbage inside the file is damage.
            raise ValueError(f"{path}: line {line_no}: not a JSON result row ({e.msg}); "
                             "repair or remove the line, then rerun") from e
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
                             "started": datetime.datetime.now(datetime.UTC)
                             .isoformat(timespec="seconds")})
        os.ftruncate(fd, 0)
        os.pwrite(fd, holder.encode(), 0)
        try:
            yield
        finally:
            # Emptied (on Ctrl-C too), never removed: a waiting opener of a removed file
            # would lock a different inode than the next benchmark's.
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the flock


def _is_json_object(line: str) -> bool:
    """Whether ``line`` is a whole JSON object: a complete row, not one torn mid-write."""
    try:
        return isinstance(json.loads(line), dict)
    except json.JSONDecodeError:
        return False


def drop_torn_tail(path) -> None:
    """Cuts a last line without its newline (a writer killed mid-write on a filesystem
    without atomic appends), so the next append starts on a line of its own; a whole row
    that only lacks its newline (a file joined or saved by hand) gets it instead."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if not data.endswith(b"\n"):
        start = data.rfind(b"\n") + 1
        with open(path, "r+b") as f:
            if _is_json_object(data[start:].decode("utf-8", errors="replace")):
                f.seek(0, os.SEEK_END)
                f.write(b"\n")
            else:
                f.truncate(start)


def check_provenance(rows: list[dict], provenance: dict, scenario_path, results_path) -> None:
    """Raises ValueError naming what differs when a row on file (of any method) has a
    provenance other than this run's: appending would mix runs that are not comparable.
    ``provenance`` maps this run's methods to theirs; other methods' are computed."""
    for row in rows:
        method = row["method"]
        if method not in provenance:
            provenance[method] = run_provenance(method, scenario_path)
        diff = differences(row.get("provenance"), provenance[method])
        if diff:
            raise ValueError(
                f"{results_path}: holds rows of another run than this one (first: episode "
                f"{row['episode_id']!r}, method {method!r}): " + "; ".join(diff)
                + ". Rerun with what wrote them, or write this run to another --out")


def render_engine_on_file(rows: list[dict], results_path) -> str | None:
    """The render engine of the rows on file, None before any pair ran; ValueError where
    they disagree. One folder, one engine: the engines give different episodes (README,
    Rendering), so a folder mixing them measures neither."""
    engines = {r["render_engine"] for r in rows if not is_error(r) and "render_engine" in r}
    if len(engines) > 1:
        raise ValueError(f"{results_path}: holds rows rendered with {' and '.join(sorted(engines))}; "
                         "one folder holds one render engine's rows")
    return next(iter(engines), None)


def check_render_engine(engine: str | None, pair, scenario_path, results_path) -> str:
    """The engine this process renders ``pair`` with (its scenario's, "gl" falling back to
    "vtk" where GL cannot start); ValueError before anything runs where the rows on file
    (``engine``) were rendered with another."""
    from clue_drake.sim.episode import episode_scenario
    from clue_drake.world.scene import gl_unavailable, resolve_render_engine

    requested = episode_scenario(pair[0], pair[1], scenario_path).camera.render_engine
    here = resolve_render_engine(requested)
    if engine is not None and here != engine:
        why = f" ({gl_unavailable()})" if here != requested else ""
        raise ValueError(f"{results_path}: its rows were rendered with {engine}, this run would "
                         f"render with {here}{why}; resume where {engine} renders (GL needs an X "
                         "display: scripts/with-display.sh), or write this run to another --out")
    return here


def _engine_error_row(row: dict, engine: str, episode: EpisodeSpec) -> dict:
    """An error row (rerun on resume) for a pair that rendered with another engine than
    the folder's: GL fell back to VTK in its worker (the X display went away)."""
    from clue_drake.sim.episode import error_row

    error = (f"rendered with {row['render_engine']}, this folder's rows with {engine} (did the "
             "X display go away?); the pair runs again on resume")
    print(f"clue-drake: warning: {episode.episode_id} under {row['method']}: {error}", file=sys.stderr)
    return {**error_row(episode, row["method"], error), "run_s": row["run_s"], "machine": row["machine"]}


def _run_pair(episode: dict, method: str, scenario_path: str | None) -> dict:
    from clue_drake.sim.episode import run_benchmark_pair

    return run_benchmark_pair(EpisodeSpec(**episode), method, scenario_path)


class BenchmarkInterrupted(KeyboardInterrupt):
    """Ctrl-C during a benchmark; its text says how far it got and how to go on."""

    def __init__(self, finished: int, todo: int, total: int):
        super().__init__(f"interrupted: {finished} of the {todo} pairs to run finished "
                         f"({total - todo + finished} of {total} on file); run the same "
                         "command again to resume")


def _ignore_sigint() -> None:
    # Workers leave Ctrl-C to the parent, which ends them: no traceback per worker.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def recording_path(out_dir, episode_id: str, method: str) -> Path:
    return Path(out_dir) / RECORDINGS_DIR / f"{episode_id}-{method}.html"


def record_pair(episode: EpisodeSpec, method: str, scenario_path: str | None, path) -> dict:
    """Runs one pair again into a Meshcat recording saved as HTML at ``path`` (the
    replay of a benchmark pair: same scenario, start and seed); returns its row."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from clue_drake.sim.episode import episode_scenario, run_episode

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return run_episode(episode_scenario(episode, method, scenario_path),
                       meshcat=Meshcat(MeshcatParams(host="localhost")), record_path=path)


def _call(task):
    function, args = task
    return function(*args)


def _timed_pair(episode: dict, method: str, scenario_path: str | None) -> dict:
    t0 = time.perf_counter()
    row = _run_pair(episode, method, scenario_path)
    row["run_s"] = round(time.perf_counter() - t0, 3)  # the pair's time in its worker
    row["machine"] = machine_provenance()  # the worker's: a Ray task may run elsewhere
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


def last_run_note(out_dir) -> str:
    """:func:`throughput_note` of the last run on file in ``out_dir`` (``last_run.json``),
    "" where none is (a folder from before the file, or one no run has finished in)."""
    path = Path(out_dir) / LAST_RUN_FILE
    if not path.exists():
        return ""
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
        return throughput_note(summary)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a benchmark run summary ({type(e).__name__}: {e}); "
                         "remove it (the next run with pairs to run writes it again)") from e


def throughput_note(summary: dict) -> str:
    """The report's line on how fast the last invocation ran (its summary)."""
    t = summary["throughput"]
    where = f"Ray at {summary['ray_address']}" if summary["ray_address"] else f"{summary['workers']} worker(s)"
    return (f"Last run: {summary['pairs_run']} pairs on {where} in {summary['wall_time_s']} s: "
            f"{t['runs_per_hour']} runs per hour, {t['mean_run_s']} s per pair, parallel "
            f"efficiency {t['parallel_efficiency']} (pair time / workers x wall time).")


def run_benchmark(episodes: list[EpisodeSpec], methods: list[str], out_dir, *, workers: int = 1,
                  scenario_path: str | None = None, ray_address: str | None = None,
                  progress: bool = True, record_failures: bool = False) -> dict:
    """Runs the pairs not yet done in ``out_dir/results.jsonl`` (no row, or an error
    row); returns counts and time. ``record_failures``: every pair of this run that
    did not succeed (and did not crash) runs once more into a recording,
    ``out_dir/recordings/EPISODE-METHOD.html``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with results_lock(out_dir):
        return _run_locked(episodes, methods, out_dir, workers=workers,
                           scenario_path=scenario_path, ray_address=ray_address,
                           progress=progress, record_failures=record_failures)


def _run_locked(episodes, methods, out_dir, *, workers, scenario_path, ray_address, progress,
                record_failures):
    results_path = out_dir / RESULTS_FILE
    drop_torn_tail(results_path)
    provenance = {m: run_provenance(m, scenario_path) for m in methods}
    on_file = read_results(out_dir)
    check_provenance(on_file, provenance, scenario_path, results_path)
    done = {pair_key(r["episode_id"], r["method"]) for r in on_file if not is_error(r)}
    todo = [(e, m) for e in episodes for m in methods if pair_key(e.episode_id, m) not in done]
    engine = render_engine_on_file(on_file, results_path)
    if todo and not ray_address:  # a local run renders as this process would: check it first
        engine = check_render_engine(engine, todo[0], scenario_path, results_path)
    by_id = {e.episode_id: e for e in episodes}
    t0 = time.time()

    written, failures, run_s = [], [], []

    def record(row):
        nonlocal engine
        rendered = None if is_error(row) else row.get("render_engine")
        if rendered:
            engine = engine or rendered  # on Ray: the first row's, as none is on file
            if rendered != engine:
                row = _engine_error_row(row, engine, by_id[row["episode_id"]])
        row["provenance"] = {**provenance[row["method"]], "machine": row.pop("machine")}
        atomic_append_line(results_path, json.dumps(row, sort_keys=True))
        written.append(row)
        run_s.append(row["run_s"])
        if not row["success"] and not is_error(row):
            failures.append((row["episode_id"], row["method"]))

    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc="(episode, method) pairs", unit="pair",
               disable=not progress)
    try:
        workers = _run_todo(todo, workers, scenario_path, ray_address, record, bar)
        bar.close()
        recorded = _record_failures(failures, by_id, out_dir, scenario_path, progress) \
            if record_failures else []
    except KeyboardInterrupt:
        bar.close()
        raise BenchmarkInterrupted(len(written), len(todo), len(episodes) * len(methods)) from None
    wall = time.time() - t0
    total = len(episodes) * len(methods)
    wanted = {pair_key(e.episode_id, m) for e in episodes for m in methods}
    failed = sum(1 for r in read_results(out_dir)
                 if is_error(r) and pair_key(r["episode_id"], r["method"]) in wanted)
    summary = {"pairs_total": total, "pairs_skipped": total - len(todo),
               "pairs_run": len(todo), "pairs_failed": failed, "wall_time_s": round(wall, 2),
               "workers": workers, "ray_address": ray_address or "",
               "throughput": throughput(run_s, wall, workers)}
    if todo:  # a run with nothing to do keeps the figures of the last one that ran pairs
        atomic_write_text(out_dir / LAST_RUN_FILE, json.dumps(summary, indent=1, sort_keys=True) + "\n")
    return {**summary, **({"recordings": [str(p) for p in recorded]} if record_failures else {})}


def _record_failures(failures, by_id, out_dir, scenario_path, progress) -> list[Path]:
    """One recording per failed pair (``by_id``: the episodes by id), in this process (a
    Meshcat per pair, one at a time)."""
    from tqdm import tqdm

    paths = []
    for episode_id, method in tqdm(failures, desc="recording failed pairs", unit="pair",
                                   disable=not progress):
        path = recording_path(out_dir, episode_id, method)
        try:
            record_pair(by_id[episode_id], method, scenario_path, path)
        except Exception as e:  # noqa: BLE001 - the results are on file; one recording is lost
            print(f"clue-drake: warning: no recording of {episode_id} under {method}: "
                  f"{type(e).__name__}: {e}", file=sys.stderr)
            continue
        paths.append(path)
    return paths


def _run_todo(todo, workers, scenario_path, ray_address, record, bar) -> int:
    """Runs ``todo``, handing each row to ``record``; returns the workers it ran on."""
    if ray_address:
        workers = _run_on_ray(todo, scenario_path, ray_address, record, bar)
    elif workers <= 1 and len(todo) <= PAIRS_PER_PROCESS:
        # Short enough to run in this process without a fresh one.
        for e, m in todo:
            record(_timed_pair(e.__dict__, m, scenario_path))
            bar.update()
    else:
        # spawn: each worker starts clean (no forked VTK/EGL or Meshcat state).
        # multiprocessing.Pool, not ProcessPoolExecutor: on Python 3.11 the latter
        # deadlocks with max_tasks_per_child.
        tasks = [(_timed_pair, (e.__dict__, m, scenario_path)) for e, m in todo]
        with multiprocessing.get_context("spawn").Pool(
                workers, initializer=_ignore_sigint, maxtasksperchild=PAIRS_PER_PROCESS) as pool:
            # Leaving the block terminates the pool: Ctrl-C does not wait for the pairs in flight.
            for row in pool.imap_unordered(_call, tasks):
                record(row)
                bar.update()
    return workers


def _run_on_ray(todo, scenario_path, address, record, bar) -> int:
    """Runs the pairs as Ray tasks; returns the cluster's CPUs (its workers)."""
    try:
        import ray
    except ImportError as e:
        raise RuntimeError("--ray needs Ray: pip install 'clue_drake[cluster]'") from e
    ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    # One CPU per pair, Ray's default; max_calls: a fresh worker process after as many
    # pairs as a local one runs.
    remote = ray.remote(max_calls=PAIRS_PER_PROCESS)(_timed_pair)
    pending = [remote.remote(e.__dict__, m, scenario_path) for e, m in todo]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        record(ray.get(ready[0]))  # rows are written here, by the driver, as locally
        bar.update()
    return max(int(ray.cluster_resources().get("CPU", 1)), 1)
