"""The benchmark as a user runs it: episodes file -> CLI -> results.jsonl + report.md,
the CI-sized version of the committed full benchmark; and the Ray path's bookkeeping."""

import json
import sys
import types

from clue_drake.cli import main
from clue_drake.eval import benchmark
from clue_drake.eval.episodes import EpisodeSpec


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
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and all(r["steps"] <= 15 for r in rows)
    assert {r["furnishing_source"] for r in rows} == {"procthor"}
    report = (out / "report.md").read_text()
    for heading in ("Success rate and SPL", "Success rate by target", "Why episodes failed",
                    "Wall time per tick"):
        assert heading in report
    assert (out / "sr_spl.png").stat().st_size > 1000
    # Running it again does nothing: every pair is on file.
    assert main(["benchmark", "--episodes", str(episodes), "--methods", "clue,vlfm",
                 "--scenario", str(scenario), "--out", str(out), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["pairs_run"] == 0


def test_unknown_method_is_a_clear_error(tmp_path, capsys):
    episodes = tmp_path / "e.json"
    episodes.write_text(json.dumps({"version": 1, "episodes": []}))
    assert main(["benchmark", "--episodes", str(episodes), "--methods", "clue,magic",
                 "--out", str(tmp_path / "o")]) == 2
    assert "magic" in capsys.readouterr().err


def test_ray_path_records_every_pair_once(tmp_path, monkeypatch):
    """Ray itself is an optional extra; a stand-in module checks the scheduling loop."""
    calls = {}

    class Ref:
        def __init__(self, value):
            self.value = value

    fake = types.SimpleNamespace(
        init=lambda **kw: calls.setdefault("init", kw),
        remote=lambda fn: types.SimpleNamespace(remote=lambda *a: Ref(fn(*a))),
        wait=lambda refs, num_returns: (refs[:num_returns], refs[num_returns:]),
        get=lambda ref: ref.value)
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setattr(benchmark, "_run_pair", lambda e, m, s: {
        "episode_id": e["episode_id"], "method": m, "target": e["target"], "success": 1.0,
        "spl": 1.0, "soft_spl": 1.0, "distance_to_goal": 0.0, "steps": 9, "end_reason": "success"})
    episodes = [EpisodeSpec(f"e{i}", 0, "toilet", [0.0, 0.0, 0.0], i, 1.0) for i in range(3)]
    summary = benchmark.run_benchmark(episodes, ["clue", "vlfm"], tmp_path, ray_address="auto",
                                      progress=False)
    assert calls["init"]["address"] == "auto"
    assert summary["pairs_run"] == 6
    rows = benchmark.read_results(tmp_path)
    assert sorted((r["episode_id"], r["method"]) for r in rows) == sorted(
        (f"e{i}", m) for i in range(3) for m in ("clue", "vlfm"))
