"""Every result row says where it came from, and a results folder never mixes runs:
appending rows of another scenario (or a folder of rows without provenance) is refused
naming what differs, and the report shows the provenance at the top."""

import json

from clue_drake.cli import main
from clue_drake.eval import benchmark
from clue_drake.eval.provenance import code_provenance, differences, run_provenance


def _row(e, m, s):
    return {"episode_id": e["episode_id"], "method": m, "target": e["target"],
            "house_seed": e["house_seed"], "success": 1, "spl": 0.5, "soft_spl": 0.5,
            "distance_to_goal": 0.1, "path_length": 8.0, "steps": 50, "end_reason": "success"}


def _setup(tmp_path, monkeypatch, *ids):
    monkeypatch.setattr(benchmark, "_run_pair", _row)
    episodes = tmp_path / "episodes.json"
    episodes.write_text(json.dumps({"version": 1, "episodes": [
        {"episode_id": i, "house_seed": 0, "target": "toilet", "start": [1.0, 2.0, 0.0],
         "seed": 3, "start_distance": 4.0} for i in ids]}))
    for steps in (15, 10):
        (tmp_path / f"s{steps}.yaml").write_text(f"method: clue\nmax_steps: {steps}\n")
    return str(episodes)


def _bench(episodes, tmp_path, scenario, methods="clue"):
    return main(["benchmark", "--episodes", episodes, "--methods", methods, "--scenario",
                 str(tmp_path / scenario), "--out", str(tmp_path / "bench"), "--no-progress"])


def test_rows_carry_provenance_and_the_report_shows_it(tmp_path, monkeypatch, capsys):
    episodes = _setup(tmp_path, monkeypatch, "e0", "e1")
    assert _bench(episodes, tmp_path, "s15.yaml", "clue,vlfm") == 0
    rows = benchmark.read_results(tmp_path / "bench")
    assert len(rows) == 4
    clue = [r["provenance"] for r in rows if r["method"] == "clue"]
    vlfm = [r["provenance"] for r in rows if r["method"] == "vlfm"]
    assert clue[0] == clue[1] and clue[0]["settings"] == {"max_steps": 15}
    # One file under two presets: two scenarios, each with its own hash.
    assert vlfm[0]["scenario_sha256"] != clue[0]["scenario_sha256"]
    assert clue[0]["code"] == code_provenance() and len(clue[0]["code"]["commit"]) == 40
    assert clue[0]["packages"]["drake"] == "1.51.1" and clue[0]["machine"]["cpus"] >= 1
    report = (tmp_path / "bench" / "report.md").read_text()
    assert report.index("## Provenance") < report.index("## Success rate, SPL")
    assert "| clue | 2 |" in report and "max_steps=15" in report
    assert "drake 1.51.1" in report and "Warning" not in report


def test_another_scenario_into_the_same_folder_is_refused_naming_what_differs(
        tmp_path, monkeypatch, capsys):
    episodes = _setup(tmp_path, monkeypatch, "e0")
    assert _bench(episodes, tmp_path, "s15.yaml") == 0
    before = (tmp_path / "bench" / "results.jsonl").read_text()
    capsys.readouterr()
    assert _bench(episodes, tmp_path, "s10.yaml") == 2
    err = capsys.readouterr().err
    assert "settings.max_steps: 15 -> 10" in err and "'e0'" in err and "another --out" in err
    assert (tmp_path / "bench" / "results.jsonl").read_text() == before
    # The same parameters from another file, under another name, are the same run.
    (tmp_path / "same.yaml").write_text("name: renamed\nmethod: clue\nmax_steps: 15\n")
    assert _bench(episodes, tmp_path, "same.yaml") == 0


def test_rows_without_provenance_are_refused(tmp_path, monkeypatch, capsys):
    episodes = _setup(tmp_path, monkeypatch, "e0", "e1")
    out = tmp_path / "bench"
    out.mkdir()
    old = _row({"episode_id": "e0", "target": "toilet", "house_seed": 0}, "clue", None)
    (out / "results.jsonl").write_text(json.dumps(old) + "\n")
    assert _bench(episodes, tmp_path, "s15.yaml") == 2
    assert "the row has none" in capsys.readouterr().err
    assert main(["report", str(out)]) == 0
    assert "unknown (rows without provenance)" in (out / "report.md").read_text()


def test_differences_name_each_changed_field():
    a = run_provenance("clue", None)
    b = json.loads(json.dumps(a))
    assert differences(a, b) == []
    b["code"]["commit"], b["packages"]["numpy"] = "f" * 40, "0.0"
    b["machine"]["host"] = "elsewhere"  # not compared: a resumed run may be elsewhere
    assert differences(a, b) == [f"code.commit: {a['code']['commit']!r} -> {'f' * 40!r}",
                                 f"packages.numpy: {a['packages']['numpy']!r} -> '0.0'"]
    b = json.loads(json.dumps(a))
    b["scenario_sha256"] = "0" * 64
    assert differences(a, b) == [f"scenario_sha256: {a['scenario_sha256'][:12]} -> 000000000000 "
                                 "(the method's default parameters)"]


def test_the_committed_folders_provenance_files_load_and_hold_only_known_fields():
    from pathlib import Path

    from clue_drake.eval.provenance import _scenario_fields, load_folder_provenance
    from clue_drake.sim.scenario import preset_scenario

    root = Path(__file__).resolve().parents[1] / "benchmarks"
    for folder in ("full_120", "ablations_24"):
        data = load_folder_provenance(root / folder)
        block = data["provenance"]
        assert block["code"] == {"commit": "0f69c2c6512f72c939572a0888e3a50324045589", "dirty": None}
        assert block["scenario_sha256"] is None and block["machine"] is None and block["settings"] == {}
        # Only the exact pins of that commit's pyproject are known.
        assert {k for k, v in block["packages"].items() if v} == {"clue_drake", "drake", "procthor"}
        assert data["equivalent_settings"] == {"camera.render_engine": "vtk", "perception.noise_scale": 0,
                                               "exploration.planning.safety_margin": 0.05}
        # Each equivalent setting names a scenario key of today's (as "settings" does).
        preset = _scenario_fields(preset_scenario("clue"))
        assert set(data["equivalent_settings"]) <= set(preset)
        # Against a run of today's code the folder's rows would differ in the commit at least.
        assert any(d.startswith("code.commit:") for d in differences(block, run_provenance("clue", None)))
    assert load_folder_provenance(root) is None  # no file: nothing
