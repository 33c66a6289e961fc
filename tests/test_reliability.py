"""Malformed inputs, as a hostile-but-fair user gives them: each is one clear line naming
the file or option and the field, the right exit code, and no output left behind; a
benchmark whose pairs fail exits non-zero and its rerun runs exactly those pairs; one
benchmark at a time writes a results folder."""

import json
import os
from pathlib import Path

import pytest

from clue_drake.cli import main
from clue_drake.eval import benchmark
from clue_drake.sim.scenario import Scenario, revalidate

REPO = Path(__file__).resolve().parents[1]
SCENARIO = str(REPO / "diagrams" / "clue.yaml")


def _episode(**changes) -> dict:
    e = {"episode_id": "e0", "house_seed": 0, "target": "toilet", "start": [1.0, 2.0, 0.0],
         "seed": 3, "start_distance": 4.0}
    return e | changes


def _row(episode_id, method, **changes) -> dict:
    return {"episode_id": episode_id, "method": method, "target": "toilet", "house_seed": 0,
            "success": 1.0, "spl": 0.5, "soft_spl": 0.5, "distance_to_goal": 0.1,
            "path_length": 8.0, "steps": 50, "end_reason": "success"} | changes


def _episodes_file(tmp_path, *episodes):
    p = tmp_path / "episodes.json"
    p.write_text(json.dumps({"version": 1, "episodes": list(episodes)}))
    return str(p)


# Each case: files to lay down ({name: text or bytes}), the command (with {tmp} for the
# folder), the exit code, what the message must name, the output that must not exist.
GOOD_EPISODES = {"episodes.json": json.dumps({"version": 1, "episodes": [_episode()]})}
CASES = {
    # CLI options
    "per_house_zero": ({}, "episodes generate --per-house 0 --out {tmp}/e.json", 2,
                       ["--per-house", ">= 1"], "e.json"),
    "houses_inverted": ({}, "episodes generate --houses 5-3 --out {tmp}/e.json", 2,
                        ["--houses", "'5-3'"], "e.json"),
    "seed_negative": ({}, "episodes generate --seed -1 --out {tmp}/e.json", 2,
                      ["--seed", ">= 0"], "e.json"),
    "workers_zero": (GOOD_EPISODES, "benchmark --episodes {tmp}/episodes.json --workers 0 "
                     "--out {tmp}/bench", 2, ["--workers"], "bench"),
    "limit_zero": (GOOD_EPISODES, "benchmark --episodes {tmp}/episodes.json --limit 0 "
                   "--out {tmp}/bench", 2, ["--limit"], "bench"),
    "no_methods": (GOOD_EPISODES, "benchmark --episodes {tmp}/episodes.json --methods , "
                   "--out {tmp}/bench", 2, ["--methods"], "bench"),
    "max_steps_zero": ({}, f"episode run --scenario {SCENARIO} --max-steps 0 --record "
                       "{tmp}/r.html", 2, ["--max-steps"], "r.html"),
    "empty_target": ({}, f"episode run --scenario {SCENARIO} --target= --record {{tmp}}/r.html",
                     2, ["--target", "non-empty"], "r.html"),
    "realtime_nan": ({}, f"episode run --scenario {SCENARIO} --realtime nan", 2,
                     ["--realtime", "finite"], None),
    "depth_negative": ({}, f"graph {SCENARIO} --depth -1 --out {{tmp}}/g.dot", 2,
                       ["--depth"], "g.dot"),
    "timeout_zero": ({}, "knowledge build --endpoint http://localhost:1 --model m --timeout 0 "
                     "--out {tmp}/k.json", 2, ["--timeout", "> 0"], "k.json"),
    "view_seconds_inf": ({}, "house view x.json --seconds inf", 2, ["--seconds"], None),
    # files
    "scenario_missing": (GOOD_EPISODES, "benchmark --episodes {tmp}/episodes.json --scenario "
                         "{tmp}/nope.yaml --out {tmp}/bench", 2, ["nope.yaml"], "bench"),
    "scenario_empty": ({"s.yaml": "", **GOOD_EPISODES}, "benchmark --episodes "
                       "{tmp}/episodes.json --scenario {tmp}/s.yaml --out {tmp}/bench", 2,
                       ["s.yaml", "empty scenario"], "bench"),
    "scenario_bad_value": ({"s.yaml": "method: clue\nmax_steps: 0\n", **GOOD_EPISODES},
                           "benchmark --episodes {tmp}/episodes.json --scenario {tmp}/s.yaml "
                           "--out {tmp}/bench", 2, ["s.yaml", "max_steps"], "bench"),
    "scenario_not_utf8": ({"s.yaml": b"method: \xff\xfe"}, "graph {tmp}/s.yaml --out {tmp}/g.dot",
                          2, ["s.yaml", "utf-8"], "g.dot"),
    "graph_empty_scenario": ({"s.yaml": "# nothing\n"}, "graph {tmp}/s.yaml --out {tmp}/g.dot",
                             2, ["s.yaml", "empty scenario"], "g.dot"),
    "house_not_utf8": ({"h.json": b"{\xff}"}, "house check {tmp}/h.json", 2, ["h.json"], None),
    "knowledge_not_utf8": ({"k.json": b"\xff"}, "knowledge show chair --file {tmp}/k.json", 2,
                           ["k.json"], None),
    "out_under_a_file": ({"afile": "", **GOOD_EPISODES}, "benchmark --episodes "
                         "{tmp}/episodes.json --out {tmp}/afile/bench", 2, ["afile"], None),
    "report_foreign_row": ({"bench/results.jsonl": '{"name": "x"}\n'}, "report {tmp}/bench", 2,
                           ["results.jsonl", "line 1", "'episode_id' missing"], "bench/report.md"),
    "report_bad_value": ({"bench/results.jsonl": json.dumps(_row("e0", "clue", spl=1.5)) + "\n"},
                         "report {tmp}/bench", 2, ["results.jsonl", "line 1", "spl"],
                         "bench/report.md"),
    "results_not_utf8": ({"bench/results.jsonl": b"\xff\n"}, "report {tmp}/bench", 2,
                         ["results.jsonl"], "bench/report.md"),
}
# episode sets: each bad field is named, before any pair runs
for name, changes, field in [
        ("house_seed_text", {"house_seed": "3x"}, "house_seed"),
        ("house_seed_bool", {"house_seed": True}, "house_seed"),
        ("target_unknown", {"target": "unicorn"}, "target"),
        ("start_nan", {"start": [0.0, float("nan"), 0.0]}, "start"),
        ("start_short", {"start": [0.0, 1.0]}, "start"),
        ("seed_negative_episode", {"seed": -4}, "seed"),
        ("start_distance_text", {"start_distance": "far"}, "start_distance"),
        ("episode_id_empty", {"episode_id": ""}, "episode_id")]:
    CASES[name] = ({"episodes.json": json.dumps({"version": 1, "episodes": [_episode(**changes)]})},
                   "benchmark --episodes {tmp}/episodes.json --out {tmp}/bench", 2,
                   ["episodes.json", f"episodes[0].{field}"], "bench")
CASES["episodes_empty"] = ({"episodes.json": json.dumps({"version": 1, "episodes": []})},
                           "benchmark --episodes {tmp}/episodes.json --out {tmp}/bench", 2,
                           ["episodes.json", "non-empty list"], "bench")
CASES["episodes_not_utf8"] = ({"episodes.json": b"\xff"}, "benchmark --episodes "
                              "{tmp}/episodes.json --out {tmp}/bench", 2, ["episodes.json"], "bench")


def _cli(argv) -> int:
    try:
        return main(argv)
    except SystemExit as e:  # argparse's own errors
        return e.code


@pytest.mark.parametrize("name", sorted(CASES))
def test_malformed_input_is_one_named_error_and_leaves_nothing(name, tmp_path, capsys):
    files, command, code, named, output = CASES[name]
    for rel, content in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
    argv = command.format(tmp=tmp_path).split()
    assert _cli(argv) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("clue-drake")
    for text in named:
        assert text in last, (text, last)
    if output is not None:
        assert not (tmp_path / output).exists()


def test_scenario_is_validated_again_after_overrides():
    s = Scenario()
    s.target = "  "
    with pytest.raises(ValueError, match=r"my\.yaml with the command-line options: Scenario\.target"):
        revalidate(s, "my.yaml")
    s.target, s.house.seed = "toilet", -2
    with pytest.raises(ValueError, match=r"Scenario\.house\.seed: expected an integer >= 0, got -2"):
        revalidate(s, "my.yaml")


def test_broken_benchmark_exits_nonzero_and_rerun_runs_only_the_failed_pairs(
        tmp_path, monkeypatch, capsys):
    """A pair that crashes is an error row: the benchmark says how many and exits 1;
    the rerun after the fix runs exactly those pairs, and the report counts the rerun."""
    broken = {"e1"}
    ran = []

    def run_pair(e, m, scenario_path):
        ran.append((e["episode_id"], m))
        if e["episode_id"] in broken:
            return _row(e["episode_id"], m, success=0.0, spl=0.0, soft_spl=0.0, steps=0,
                        end_reason="error", error="RuntimeError: broken house")
        return _row(e["episode_id"], m)

    monkeypatch.setattr(benchmark, "_run_pair", run_pair)
    episodes = _episodes_file(tmp_path, *[_episode(episode_id=f"e{i}") for i in range(3)])
    out = tmp_path / "bench"
    argv = ["benchmark", "--episodes", episodes, "--methods", "clue,vlfm", "--out", str(out),
            "--no-progress"]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["pairs_failed"] == 2
    assert "2 of 6 pairs failed" in captured.err
    assert len(ran) == 6

    broken.clear()  # the fix
    ran.clear()
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert sorted(ran) == [("e1", "clue"), ("e1", "vlfm")]
    assert (summary["pairs_run"], summary["pairs_skipped"], summary["pairs_failed"]) == (2, 4, 0)
    rows = benchmark.read_results(out)
    assert len(rows) == 6 and not any(benchmark.is_error(r) for r in rows)
    assert "| clue | 3 | 100.0 |" in (out / "report.md").read_text()
    # The error rows stay on file (append-only), superseded by the reruns.
    assert (out / "results.jsonl").read_text().count('"end_reason": "error"') == 2


def _pair_in_this_process(e, m, scenario_path):
    # Module-level, so a spawned worker finds it by name: the row says which process ran it.
    return _row(e["episode_id"], m, worker_pid=os.getpid(), run_s=0.0, machine={})


@pytest.mark.parametrize("workers", [1, 2])
def test_a_worker_process_runs_at_most_pairs_per_process_pairs(tmp_path, monkeypatch, workers):
    """pydrake keeps every diagram a process built, so a long benchmark hands its pairs to
    processes that are replaced after PAIRS_PER_PROCESS pairs, with 1 worker as with 2."""
    monkeypatch.setattr(benchmark, "PAIRS_PER_PROCESS", 2)
    monkeypatch.setattr(benchmark, "_timed_pair", _pair_in_this_process)
    episodes = _episodes_file(tmp_path, *[_episode(episode_id=f"e{i}") for i in range(5)])
    out = tmp_path / "bench"
    assert main(["benchmark", "--episodes", episodes, "--methods", "clue", "--out", str(out),
                 "--workers", str(workers), "--no-progress"]) == 0
    pids = [r["worker_pid"] for r in benchmark.read_results(out)]
    assert len(pids) == 5 and os.getpid() not in pids
    assert max(pids.count(p) for p in set(pids)) <= 2 and len(set(pids)) >= 3


def test_second_benchmark_on_the_same_folder_is_refused_naming_the_holder(
        tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(benchmark, "_run_pair", lambda e, m, s: _row(e["episode_id"], m))
    episodes = _episodes_file(tmp_path, _episode())
    out = tmp_path / "bench"
    out.mkdir()
    with benchmark.results_lock(out):
        holder = json.loads((out / benchmark.LOCK_FILE).read_text())
        assert holder["pid"] == os.getpid() and holder["host"] and holder["started"]
        assert main(["benchmark", "--episodes", episodes, "--methods", "clue", "--out",
                     str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert "benchmark.lock" in err and f'"pid": {os.getpid()}' in err
        assert not (out / benchmark.RESULTS_FILE).exists()
    # Released: the benchmark now runs, and leaves the lock file empty.
    assert main(["benchmark", "--episodes", episodes, "--methods", "clue", "--out", str(out),
                 "--no-progress"]) == 0
    assert (out / benchmark.LOCK_FILE).read_text() == ""


def test_stale_lock_of_a_dead_holder_is_taken_over_with_a_notice(tmp_path, capsys):
    dead = {"pid": 2**22 + 12345, "host": "elsewhere", "started": "2026-01-01T00:00:00+00:00"}
    (tmp_path / benchmark.LOCK_FILE).write_text(json.dumps(dead))
    with benchmark.results_lock(tmp_path):
        assert json.loads((tmp_path / benchmark.LOCK_FILE).read_text())["pid"] == os.getpid()
    err = capsys.readouterr().err
    assert "taking over the lock" in err and str(dead["pid"]) in err and "no longer running" in err


def test_results_file_damaged_inside_is_an_error_but_a_torn_tail_is_not(tmp_path):
    good = [json.dumps(_row(f"e{i}", "clue")) for i in range(2)]
    path = tmp_path / benchmark.RESULTS_FILE
    path.write_text(good[0] + "\n" + good[1] + "\n" + '{"episode_id": "e2", "meth')
    assert [r["episode_id"] for r in benchmark.read_results(tmp_path)] == ["e0", "e1"]
    path.write_text(good[0] + "\nnot json\n" + good[1] + "\n")
    with pytest.raises(ValueError, match=r"results.jsonl: line 2: not a JSON result row"):
        benchmark.read_results(tmp_path)


def test_a_whole_last_row_without_its_newline_is_kept_and_a_torn_one_cut(tmp_path):
    good = [json.dumps(_row(f"e{i}", "clue")) for i in range(2)]
    path = tmp_path / benchmark.RESULTS_FILE
    path.write_text(good[0] + "\n" + good[1])  # joined by hand: no newline at the end
    assert [r["episode_id"] for r in benchmark.read_results(tmp_path)] == ["e0", "e1"]
    benchmark.drop_torn_tail(path)  # as a resume does before appending
    assert path.read_text() == good[0] + "\n" + good[1] + "\n"
    path.write_text(good[0] + "\n" + good[1][:-1])  # torn one character short
    assert [r["episode_id"] for r in benchmark.read_results(tmp_path)] == ["e0"]
    benchmark.drop_torn_tail(path)
    assert path.read_text() == good[0] + "\n"
