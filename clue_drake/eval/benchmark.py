"""Run every (episode, method) pair, in parallel, resumable.

Each finished pair is appended to ``results.jsonl`` as one JSON line with a single
atomic append, so a killed run loses at most the pairs in flight and a restart skips
every pair already on file. Work spreads over local processes, or over a Ray cluster
when given ``ray_address`` (the ``cluster`` extra).
"""

from __future__ import annotations

import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from clue_drake.eval.episodes import EpisodeSpec
from clue_drake.util.io import atomic_append_line

RESULTS_FILE = "results.jsonl"


def pair_key(episode_id: str, method: str) -> str:
    return f"{episode_id}|{method}"


def read_results(out_dir) -> list[dict]:
    """Every whole line of the results file; a torn last line (a killed writer on a
    filesystem without atomic appends) is ignored and that pair reruns."""
    path = Path(out_dir) / RESULTS_FILE
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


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


def run_benchmark(episodes: list[EpisodeSpec], methods: list[str], out_dir, *, workers: int = 1,
                  scenario_path: str | None = None, ray_address: str | None = None,
                  progress: bool = True) -> dict:
    """Runs the pairs not yet in ``out_dir/results.jsonl``; returns counts and time."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / RESULTS_FILE
    drop_torn_tail(results_path)
    done = {pair_key(r["episode_id"], r["method"]) for r in read_results(out_dir)}
    todo = [(e, m) for e in episodes for m in methods if pair_key(e.episode_id, m) not in done]
    t0 = time.time()

    def record(row):
        atomic_append_line(results_path, json.dumps(row, sort_keys=True))

    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc="episodes", unit="pair", disable=not progress)
    if ray_address:
        _run_on_ray(todo, scenario_path, ray_address, record, bar)
    elif workers <= 1:
        for e, m in todo:
            record(_run_pair(e.__dict__, m, scenario_path))
            bar.update()
    else:
        # spawn: each worker starts clean (no forked VTK/EGL or Meshcat state).
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = [pool.submit(_run_pair, e.__dict__, m, scenario_path) for e, m in todo]
            for f in as_completed(futures):
                record(f.result())
                bar.update()
    bar.close()
    return {"pairs_total": len(episodes) * len(methods), "pairs_skipped": len(done),
            "pairs_run": len(todo), "wall_time_s": round(time.time() - t0, 2),
            "workers": workers, "ray_address": ray_address or ""}


def _run_on_ray(todo, scenario_path, address, record, bar):
    try:
        import ray
    except ImportError as e:
        raise RuntimeError("--ray needs Ray: pip install 'clue_drake[cluster]'") from e
    ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(_run_pair)
    pending = [remote.remote(e.__dict__, m, scenario_path) for e, m in todo]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        record(ray.get(ready[0]))
        bar.update()
