"""A benchmark pair replays exactly: `episode run --episode FILE:ID` under the same
--scenario and --method gives the benchmark row's metrics, and `benchmark
--record-failures` records every pair that failed."""

import json

from clue_drake.cli import main
from clue_drake.eval import benchmark
from clue_drake.viz.recording import external_resources

METRICS = ("success", "spl", "soft_spl", "distance_to_goal", "path_length", "steps",
           "end_reason", "start", "final_pose", "contacts", "seed", "house_seed")


def test_replay_of_a_benchmark_pair_gives_its_metrics_and_failures_are_recorded(
        tmp_path, capsys):
    episodes = tmp_path / "episodes.json"
    assert main(["episodes", "generate", "--houses", "3", "--per-house", "1", "--seed", "4",
                 "--out", str(episodes)]) == 0
    scenario = tmp_path / "short.yaml"
    scenario.write_text("method: clue\nmax_steps: 12\n")  # too short to succeed
    out = tmp_path / "bench"
    argv = ["benchmark", "--episodes", str(episodes), "--methods", "vlfm", "--scenario",
            str(scenario), "--out", str(out), "--no-progress", "--record-failures"]
    capsys.readouterr()
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    [row] = benchmark.read_results(out)
    assert row["end_reason"] == "timeout" and row["steps"] == 12
    assert summary["recordings"] == [str(benchmark.recording_path(out, row["episode_id"], "vlfm"))]
    assert external_resources((out / "recordings" / f"{row['episode_id']}-vlfm.html").read_text()) == []

    assert main(["episode", "run", "--episode", f"{episodes}:{row['episode_id']}", "--method",
                 "vlfm", "--scenario", str(scenario), "--json"]) == 0
    captured = capsys.readouterr()
    replay = json.loads(captured.out)
    assert {k: replay[k] for k in METRICS} == {k: row[k] for k in METRICS}
    assert row["provenance"]["scenario_sha256"][:12] in captured.err


def test_replay_refuses_settings_the_episode_owns(tmp_path, capsys):
    episodes = tmp_path / "episodes.json"
    episodes.write_text(json.dumps({"version": 1, "episodes": [
        {"episode_id": "e0", "house_seed": 0, "target": "toilet", "start": [1.0, 2.0, 0.0],
         "seed": 3, "start_distance": 4.0}]}))
    assert main(["episode", "run", "--episode", f"{episodes}:e0", "--seed", "2",
                 "--max-steps", "5"]) == 2
    assert "drop --seed, --max-steps" in capsys.readouterr().err
    assert main(["episode", "run", "--episode", f"{episodes}:e9"]) == 2
    err = capsys.readouterr().err
    assert "episodes.json: no episode 'e9' (it holds 1, e.g. 'e0')" in err
