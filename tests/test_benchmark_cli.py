"""The benchmark as a user runs it: episodes file -> CLI -> results.jsonl + report.md,
the CI-sized version of the committed full benchmark; and the same on a local Ray cluster."""

import json
import subprocess
import sys
import time

import pytest

from clue_drake.cli import main
from clue_drake.eval import benchmark
from clue_drake.eval.episodes import load_episodes


def test_small_benchmark_through_the_cli(tmp_path, capsys):
    episodes = tmp_path / "episodes.json"
    assert main(["episodes", "generate", "--houses", "0-1", "--per-house", "1",
                 "--out", str(episodes)]) == 0
    data = json.loads(episodes.read_text())
    assert [e["target"] for e in data["episodes"]] == ["chair", "bed"]  # HM3D order, cycled
    scenario = tmp_path / "short.yaml"
    scenario.write_text("method: clue\nmax_steps: 15\n")
    out = tmp_path / "bench"
    capsys.readouterr()
    assert main(["benchmark", "--episodes", str(episodes), "--methods", "clue,vlfm",
                 "--workers", "2", "--scenario", str(scenario), "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["pairs_run"] == 4 and summary["pairs_skipped"] == 0
    assert summary["throughput"]["runs_per_hour"] == pytest.approx(
        3600 * 4 / summary["wall_time_s"], rel=0.01)
    assert 0 < summary["throughput"]["parallel_efficiency"] <= 1
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and all(r["steps"] <= 15 for r in rows)
    assert {r["furnishing_source"] for r in rows} == {"procthor"}
    report = (out / "report.md").read_text()
    for heading in ("Success rate, SPL, SoftSPL and distance to goal", "Success rate by target", "Why episodes failed",
                    "Wall time per tick", "runs per hour"):
        assert heading in report
    assert (out / "sr_spl.png").stat().st_size > 1000
    # Running it again does nothing: every pair is on file.
    assert main(["benchmark", "--episodes", str(episodes), "--methods", "clue,vlfm",
                 "--scenario", str(scenario), "--out", str(out), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["pairs_run"] == 0
    # ... and keeps the throughput of the run that ran the pairs, as a later report does.
    last_run = (f"Last run: 4 pairs on 2 worker(s) in {summary['wall_time_s']} s: "
                f"{summary['throughput']['runs_per_hour']} runs per hour")
    assert last_run in (out / "report.md").read_text()
    assert main(["report", str(out)]) == 0
    assert last_run in (out / "report.md").read_text()


def test_unknown_method_is_a_clear_error(tmp_path, capsys):
    episodes = tmp_path / "e.json"
    episodes.write_text(json.dumps({"version": 1, "episodes": []}))
    assert main(["benchmark", "--episodes", str(episodes), "--methods", "clue,magic",
                 "--out", str(tmp_path / "o")]) == 2
    assert "magic" in capsys.readouterr().err


@pytest.mark.slow
def test_ray_benchmark_killed_and_resumed_gives_the_process_pools_results(tmp_path, monkeypatch):
    """A real local Ray cluster, on loopback only: with this variable Ray binds
    127.0.0.1 rather than the machine's address (a cluster of one machine)."""
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray

    episodes = tmp_path / "episodes.json"
    assert main(["episodes", "generate", "--houses", "0-1", "--per-house", "1",
                 "--out", str(episodes)]) == 0
    scenario = tmp_path / "short.yaml"
    scenario.write_text("method: clue\nmax_steps: 20\n")  # enough to drive under either engine
    args = ["benchmark", "--episodes", str(episodes), "--methods", "clue,vlfm",
            "--scenario", str(scenario), "--no-progress"]
    assert main(args + ["--workers", "2", "--out", str(tmp_path / "pool")]) == 0
    out = tmp_path / "ray"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        address = ray.get_runtime_context().gcs_address
        assert address.startswith("127.0.0.1:")
        # A second driver, as `clue-drake benchmark --ray ADDRESS` on a cluster, killed
        # once its first row is on file.
        driver = subprocess.Popen([sys.executable, "-m", "clue_drake.cli", *args, "--ray", address,
                                   "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        results = out / benchmark.RESULTS_FILE
        while driver.poll() is None and not (results.exists() and results.stat().st_size):
            time.sleep(0.05)
        driver.kill()
        driver.wait()
        killed = len(benchmark.read_results(out))
        assert 1 <= killed < 4
        summary = benchmark.run_benchmark(load_episodes(episodes), ["clue", "vlfm"], out,
                                          scenario_path=str(scenario), ray_address=address,
                                          progress=False)
    finally:
        ray.shutdown()
    assert (summary["pairs_skipped"], summary["pairs_run"], summary["workers"]) == (killed, 4 - killed, 2)
    keys = ("success", "spl", "soft_spl", "distance_to_goal", "path_length", "steps",
            "final_pose", "end_reason", "render_engine")
    pool = {(r["episode_id"], r["method"]): {k: r[k] for k in keys}
            for r in benchmark.read_results(tmp_path / "pool")}
    on_ray = {(r["episode_id"], r["method"]): {k: r[k] for k in keys} for r in benchmark.read_results(out)}
    assert on_ray == pool and len(pool) == 4
    assert any(r["path_length"] > 0.1 for r in pool.values())  # they drove, not only spun


def test_a_damaged_last_run_summary_is_an_error_naming_it(tmp_path):
    assert benchmark.last_run_note(tmp_path) == ""  # no run finished here yet
    (tmp_path / benchmark.LAST_RUN_FILE).write_text('{"pairs_run": 3}')
    with pytest.raises(ValueError, match="last_run.json: not a benchmark run summary"):
        benchmark.last_run_note(tmp_path)


def test_throughput_is_runs_per_hour_and_busy_share():
    t = benchmark.throughput([10.0, 20.0, 30.0], wall_s=40.0, workers=2)
    assert t == {"runs_per_hour": 270.0, "mean_run_s": 20.0, "parallel_efficiency": 0.75}
    assert benchmark.throughput([], wall_s=0.0, workers=1)["runs_per_hour"] == 0.0
