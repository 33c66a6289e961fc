"""The report is total over its rows: property-based tests (Hypothesis) that any set of
result rows gives figures inside their bounds, a report and its plots, and never an
exception; the issue's perfect run through the CLI exits 0."""

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from clue_drake.cli import main
from clue_drake.eval import benchmark
from clue_drake.eval.benchmark import RESULTS_FILE
from clue_drake.eval.episodes import EpisodeSpec, save_episodes
from clue_drake.eval.metrics import bootstrap_mean_interval, bounded_mean, wilson_interval
from clue_drake.eval.report import contact_summary, summarize, write_report

# Fixed and derandomized: CI draws the same examples every run, and writes no database.
CI = settings(derandomize=True, database=None, deadline=None,
              suppress_health_check=[HealthCheck.too_slow])

METHODS = ["clue", "vlfm", "apexnav"]
UNIT = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 1.0))
ROW = st.fixed_dictionaries(
    {"episode_id": st.sampled_from([f"e{i}" for i in range(5)]),
     "method": st.sampled_from(METHODS),
     "target": st.sampled_from(["chair", "bed", "toilet", "tv_monitor"]),
     "house_seed": st.one_of(st.none(), st.integers(0, 3)),
     "success": st.sampled_from([0.0, 1.0]),
     "spl": UNIT, "soft_spl": UNIT,
     "distance_to_goal": st.one_of(st.floats(0.0, 1e6), st.just(math.inf)),
     "path_length": st.floats(0.0, 1e7),
     "steps": st.integers(0, 10**9),
     "end_reason": st.sampled_from(["success", "false_positive", "timeout", "stuck", "error"])},
    # Error rows carry none of these.
    optional={"entropy": st.floats(0.0, 1.0), "contacts": st.integers(0, 10**6),
              "stage_ms": st.dictionaries(st.sampled_from(["render", "mapping", "tick_total"]),
                                          st.floats(0.0, 1e5), max_size=3),
              "furnishing_source": st.just("procthor")})
# One row per pair, as the report reads them (read_results keeps each pair's last row).
ROWS = st.lists(ROW, max_size=24, unique_by=lambda r: (r["episode_id"], r["method"]))


def _row(episode_id, method, target="toilet", success=1.0, spl=1.0, **extra):
    return {"episode_id": episode_id, "method": method, "target": target, "house_seed": 40,
            "success": success, "spl": spl, "soft_spl": spl, "distance_to_goal": 0.1,
            "path_length": 3.0, "steps": 40, "end_reason": "success" if success else "timeout",
            "entropy": 0.4, "stage_ms": {"render": 5.0}, **extra}


PERFECT = [_row(f"e{i}", m) for i in range(4) for m in ("clue", "vlfm")]  # the issue's run
EDGE_CASES = [
    PERFECT,
    [_row(f"e{i}", m, success=0.0, spl=0.0) for i in range(4) for m in METHODS],  # all fail
    [_row("e0", "clue")],  # one episode
    [_row("e0", "clue", "bed"), _row("e1", "vlfm", "chair")],  # a target with no runs of a method
    [{k: v for k, v in _row("e0", "clue", success=0.0, spl=0.0).items()
      if k not in ("entropy", "stage_ms")} | {"end_reason": "error"}],  # error rows only
    [_row(f"e{i}", "clue", spl=0.1) for i in range(3)],  # mean of 0.1s rounds above 0.1
    [_row("e0", "clue", steps=10**9, path_length=1e7, spl=0.0, success=1.0)],  # very long run
    [],  # nothing on file yet
]


def _check_bounds(low, estimate, high):
    assert 0.0 <= low <= estimate <= high <= 1.0, (low, estimate, high)


@settings(CI, max_examples=300)
@given(st.integers(0, 10**6), st.integers(0, 10**6))
@example(4, 4)  # upper bound 0.9999999999999999 before the clamp
def test_wilson_interval_brackets_the_rate(k, n):
    k, n = min(k, n), max(k, n)
    if n == 0:
        assert all(math.isnan(v) for v in wilson_interval(k, n))
        return
    low, high = wilson_interval(k, n)
    _check_bounds(low, k / n, high)


def test_wilson_clamps_at_the_ends():
    assert wilson_interval(4, 4)[1] == 1.0
    assert wilson_interval(0, 4)[0] == 0.0
    assert wilson_interval(4, 4)[0] == pytest.approx(0.5101, abs=1e-4)  # 4 / (4 + z^2)


@settings(CI, max_examples=150)
@given(st.lists(UNIT, min_size=1, max_size=40))
@example([0.1, 0.1, 0.1])
def test_bootstrap_interval_brackets_the_mean(values):
    mean = bounded_mean(values)
    low, high = bootstrap_mean_interval(values, seed=0, resamples=200)
    assert min(values) <= low <= mean <= high <= max(values)


def test_bounded_mean_stays_in_range():
    assert np.mean([0.1] * 3) > 0.1  # why it exists
    assert bounded_mean([0.1] * 3) == 0.1
    assert math.isnan(bounded_mean([]))


@settings(CI, max_examples=120)
@given(ROWS)
def test_summary_figures_inside_their_bounds(rows):
    summary = summarize(rows, ["clue", "objects_only"])
    assert set(summary) == {r["method"] for r in rows} | {"clue", "objects_only"}
    for method, s in summary.items():
        rs = [r for r in rows if r["method"] == method]
        assert s["n"] == len(rs)
        if not rs:
            assert math.isnan(s["sr"]) and math.isnan(s["spl"])
            continue
        assert s["sr"] == sum(r["success"] for r in rs) / len(rs)
        _check_bounds(s["sr_ci"][0], s["sr"], s["sr_ci"][1])
        _check_bounds(s["spl_ci"][0], s["spl"], s["spl_ci"][1])
        assert 0.0 <= s["soft_spl"] <= 1.0
        _check_bounds(s["soft_spl_ci"][0], s["soft_spl"], s["soft_spl_ci"][1])
        assert 0.0 <= s["dtg"] <= 1e3 and s["steps"] >= 0
        assert s["dtg_ci"][0] <= s["dtg"] <= s["dtg_ci"][1]


@settings(CI, max_examples=80)
@given(ROWS)
def test_contact_figures_inside_their_bounds(rows):
    for c in contact_summary(rows, METHODS):
        rs = [r for r in rows if r["method"] == c["method"] and "contacts" in r]
        assert c["n"] == len(rs)
        if not rs:
            assert math.isnan(c["per_episode"]) and math.isnan(c["per_100m"])
            continue
        hits = [r["contacts"] for r in rs]
        assert c["per_episode_ci"][0] <= c["per_episode"] == bounded_mean(hits) <= c["per_episode_ci"][1]
        assert min(hits) <= c["per_episode_ci"][0] and c["per_episode_ci"][1] <= max(hits)
        if sum(r["path_length"] for r in rs) > 0:
            assert c["per_100m_ci"][0] <= c["per_100m"] <= c["per_100m_ci"][1]
        if c["method"] != METHODS[0] and c["n_shared"]:
            assert c["d_per_episode_ci"][0] <= c["d_per_episode"] <= c["d_per_episode_ci"][1]


def _write_rows(folder: Path, rows) -> None:
    (folder / RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in rows))


def _report_ok(rows) -> str:
    with tempfile.TemporaryDirectory() as d:
        _write_rows(Path(d), rows)
        text = write_report(d, methods=["clue", "vlfm", "objects_only"]).read_text()
        for png in ("sr_spl.png", "sr_by_target.png"):
            data = (Path(d) / png).read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    return text


@settings(CI, max_examples=8)
@given(ROWS)
def test_any_rows_give_a_report_and_plots(rows):
    text = _report_ok(rows)
    summary = summarize(rows, ["clue", "vlfm", "objects_only"])
    for method, s in summary.items():
        sr = "—" if s["n"] == 0 else f"{100 * s['sr']:.1f}"
        assert f"| {method} | {s['n']} | {sr} |" in text


@pytest.mark.parametrize("rows", EDGE_CASES, ids=[
    "perfect", "all_fail", "one_episode", "target_missing_for_a_method", "error_rows_only",
    "rounding_above_mean", "very_long_run", "no_rows"])
def test_edge_cases_give_a_report_and_plots(rows):
    text = _report_ok(rows)
    # objects_only never ran: listed with n = 0 and no figures.
    assert "| objects_only | 0 | — | —–— |" in text


def test_perfect_run_reports_full_marks():
    text = _report_ok(PERFECT)
    assert "| clue | 4 | 100.0 | 51.0–100.0 | 100.0 | 100.0–100.0 |" in text


def test_softspl_and_dtg_come_with_their_intervals():
    # Two episodes: a resampled mean is the lower value, the mean or the upper one
    # (1/4, 1/2, 1/4), so the 95% percentile interval spans the two values.
    rows = [_row("e0", "clue", spl=0.2, distance_to_goal=1.0),
            _row("e1", "clue", spl=0.6, distance_to_goal=3.0)]
    text = _report_ok(rows)
    assert "| 40.0 | 20.0–60.0 | 2.00 | 1.00–3.00 | 40 |" in text


def test_report_needs_a_results_file(tmp_path):
    with pytest.raises(ValueError, match="results.jsonl"):
        write_report(tmp_path)


def test_perfect_benchmark_exits_zero_with_a_report(tmp_path, monkeypatch, capsys):
    """The issue's run (every pair succeeds) through the CLI: exit 0, report written,
    and ``clue-drake report`` on the folder works too."""
    monkeypatch.setattr(benchmark, "_run_pair", lambda e, m, s: _row(e["episode_id"], m))
    episodes = tmp_path / "episodes.json"
    save_episodes([EpisodeSpec(f"e{i}", 40, "toilet", [0.0, 0.0, 0.0], i, 3.0)
                   for i in range(4)], episodes)
    out = tmp_path / "bench"
    assert main(["benchmark", "--episodes", str(episodes), "--methods", "clue,vlfm",
                 "--out", str(out), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["pairs_run"] == 8
    assert "| vlfm | 4 | 100.0 | 51.0–100.0 |" in (out / "report.md").read_text()
    assert main(["report", str(out)]) == 0


def test_the_report_sums_the_pair_time_on_file_per_machine(tmp_path):
    def machine(host, cpus):
        return {"provenance": {"machine": {"host": host, "cpus": cpus}}}

    rows = [_row("e0", "clue", run_s=1800.0, **machine("vm", 2)), _row("e0", "vlfm", run_s=900.0, **machine("vm", 2)),
            _row("e1", "clue", run_s=3600.0, **machine("big", 16)), _row("e1", "vlfm")]  # no run_s: not counted
    _write_rows(tmp_path, rows)
    text = write_report(tmp_path).read_text()
    assert ("Pair time on file: 1.8 h, the pairs' own times summed (wall time is this over the workers "
            "that ran them at once): big, 16 CPUs: 1.0 h over 1 run; vm, 2 CPUs: 0.8 h over 2 runs.") in text
    _write_rows(tmp_path, [_row("e0", "clue")])
    assert "Pair time on file" not in write_report(tmp_path).read_text()

def test_failure_taxonomy_contacts_and_unequal_n(tmp_path):
    def row(i, method, end_reason, contacts):
        return {"episode_id": f"e{i}", "method": method, "target": "bed", "house_seed": 0,
                "success": int(end_reason == "success"), "spl": 0.0, "soft_spl": 0.0,
                "distance_to_goal": 1.0, "path_length": 3.0, "steps": 40,
                "end_reason": end_reason, "contacts": contacts}

    _write_rows(tmp_path, [row(0, "clue", "success", 0), row(1, "clue", "false_positive", 2),
                           row(2, "clue", "timeout", 0), row(3, "clue", "stuck", 1),
                           row(0, "vlfm", "no_frontier", 0), row(1, "vlfm", "success", 0)])
    text = write_report(tmp_path).read_text()
    assert ("| method | n | success | false positive | missed target | out of steps | no frontier | stuck "
            "| error | other | contacts / episode | episodes with a contact | contacts / 100 m driven |") in text
    # Rows without sightings keep their end reason, and the report says how many there are.
    # clue: 3 contacts over 4 x 3 m = 25 per 100 m.
    assert "| clue | 4 | 25.0 | 25.0 | 0.0 | 25.0 | 0.0 | 25.0 | 0.0 | 0 | 0.75 | 50.0 | 25.00 |" in text
    assert "| vlfm | 2 | 50.0 | 0.0 | 0.0 | 0.0 | 50.0 | 0.0 | 0.0 | 0 | 0.00 | 0.0 | 0.00 |" in text
    # Intervals: vlfm never touched anything; clue minus vlfm on e0 and e1 is 0 and 2
    # contacts, a mean of 1 whose bootstrap resamples are 0, 1 or 2.
    assert "| contacts / 100 m driven | 95% CI | n shared | Δ contacts / episode (clue − other) |" in text
    assert "| vlfm | 2 | 0.00 | 0.00–0.00 | 0.00 | 0.00–0.00 | 2 | +1.00 | +0.00 to +2.00 |" in text
    assert "| clue | 4 | 0.75 | " in text
    assert "different numbers of episodes (clue 4, vlfm 2)" in text
    assert "6 runs predate sightings" in text


def test_missed_target_takes_the_failures_whose_target_was_in_view(tmp_path):
    def row(i, end_reason, missed):
        return {"episode_id": f"e{i}", "method": "clue", "target": "bed", "house_seed": 0,
                "success": int(end_reason == "success"), "spl": 0.0, "soft_spl": 0.0,
                "distance_to_goal": 1.0, "path_length": 3.0, "steps": 40, "end_reason": end_reason,
                "contacts": 0, "missed_target": missed}

    # A seen target: timeout, no frontier and stuck become missed targets; a false positive
    # stays one (its own category); unseen failures keep their reason.
    _write_rows(tmp_path, [row(0, "success", False), row(1, "timeout", True), row(2, "stuck", True),
                           row(3, "no_frontier", True), row(4, "timeout", False),
                           row(5, "false_positive", False), row(6, "stuck", False),
                           row(7, "success", False)])
    text = write_report(tmp_path).read_text()
    assert "| clue | 8 | 25.0 | 12.5 | 37.5 | 12.5 | 0.0 | 12.5 | 0.0 | 0 | 0.00 | 0.0 | 0.00 |" in text
    assert "predate sightings" not in text


def test_a_folder_provenance_file_speaks_for_rows_without_their_own(tmp_path):
    committed = Path(__file__).resolve().parents[1] / "benchmarks" / "full_120" / "provenance.json"
    (tmp_path / "provenance.json").write_text(committed.read_text())
    _write_rows(tmp_path, [_row("e0", "clue"), _row("e0", "vlfm")])
    text = write_report(tmp_path).read_text()
    assert "unknown (rows without provenance)" not in text
    assert "| clue | 1 | preset (unknown) | none | 0f69c2c6512f | unknown | unknown |" in text
    assert "drake 1.51.1" in text and "numpy unknown" in text
    assert ("camera.render_engine=vtk, perception.noise_scale=0, "
            "exploration.planning.safety_margin=0.05") in text
    (tmp_path / "provenance.json").write_text('{"provenance": {}, "notes": []}')
    with pytest.raises(ValueError, match=r"provenance.json: expected exactly the fields"):
        write_report(tmp_path)


def test_paired_comparisons_use_only_the_shared_episodes(tmp_path):
    from clue_drake.eval.report import paired_comparisons

    rows = ([_row(f"e{i}", "clue", success=1.0, spl=0.6) for i in range(5)]
            + [_row(f"e{i}", "vlfm", success=float(i < 2), spl=0.5 if i < 2 else 0.0) for i in range(4)])
    (c,) = paired_comparisons(rows, ["clue", "vlfm"])
    # e4 has no vlfm run: 4 shared; clue alone succeeds on e2, e3.
    assert (c["n"], c["only_reference"], c["only_method"]) == (4, 2, 0)
    assert c["d_sr"] == pytest.approx(0.5) and c["mcnemar_p"] == pytest.approx(0.5)
    assert c["d_spl"] == pytest.approx((0.1 + 0.1 + 0.6 + 0.6) / 4)
    (tmp_path / RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in rows))
    report = write_report(tmp_path).read_text()
    assert "## Paired comparisons with clue (same episodes)" in report
    assert "| vlfm | 4 | +50.0 | 2 / 0 | 0.500 | +35.0 |" in report


def test_the_reference_method_is_the_one_asked_for(tmp_path, capsys):
    rows = ([_row(f"e{i}", "clue", success=1.0, spl=0.6) for i in range(4)]
            + [_row(f"e{i}", "vlfm", success=float(i < 2), spl=0.5 if i < 2 else 0.0) for i in range(4)]
            + [_row(f"e{i}", "apexnav", success=0.0, spl=0.0) for i in range(4)])
    _write_rows(tmp_path, rows)
    assert main(["report", str(tmp_path), "--reference", "vlfm"]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "## Paired comparisons with vlfm (same episodes)" in report
    # vlfm minus clue: clue alone succeeds on e2, e3; SPL (-0.1 - 0.1 - 0.6 - 0.6) / 4.
    assert "| clue | 4 | -50.0 | 0 / 2 | 0.500 | -35.0 |" in report
    assert "| apexnav | 4 | +50.0 | 2 / 0 | 0.500 | +25.0 |" in report
    # Without it: clue, which ran; without clue: the first by name.
    assert "## Paired comparisons with clue" in write_report(tmp_path).read_text()
    _write_rows(tmp_path, [r for r in rows if r["method"] != "clue"])
    assert "## Paired comparisons with apexnav" in write_report(tmp_path).read_text()
    # A method without rows: a clear error, and the report on file stays as it was.
    before = (tmp_path / "report.md").read_text()
    capsys.readouterr()
    assert main(["report", str(tmp_path), "--reference", "clue"]) == 2
    assert ("reference method 'clue' has no rows (methods: apexnav, vlfm)"
            in capsys.readouterr().err)
    assert (tmp_path / "report.md").read_text() == before


def test_verification_cost_and_the_issue_18_plots(tmp_path):
    cost = {"verify_views": 3, "verify_ticks": 20, "verify_metres": 4.0, "verify_accept": 1, "verify_reject": 1,
            "verify_defer": 0, "verify_single_view": 0, "verify_view_on_the_way": 1,
            "verify_view_another_range": 1, "verify_right": 1}
    rows = [_row("e0", "clue", start_distance=3.0, **cost),
            _row("e1", "clue", success=0.0, spl=0.0, start_distance=9.0, **{**cost, "verify_views": 1})]
    (tmp_path / RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in rows))
    report = write_report(tmp_path).read_text()
    assert "| clue | 2 | 2.00 | 20.0 | 4.00 | 2 / 2 / 0 | 0 | 2 | 2 | 2 of 4 |" in report
    for name in ("failures.png", "sr_vs_entropy.png", "spl_vs_distance.png"):
        assert (tmp_path / name).stat().st_size > 1000 and f"]({name})" in report


def test_p_values_are_written_as_a_sentence_writes_them():
    from clue_drake.eval.report import p_text

    assert p_text(0.0321) == "p = 0.032"
    assert p_text(0.0005) == "p = 0.001"  # 0.0005 still rounds up to what it shows
    assert p_text(0.0004999) == "p < 0.001"
    assert p_text(0.0) == "p < 0.001"
    assert p_text(1.0) == "p = 1.000"
    assert p_text(float("nan")) == "p = —"


def test_table_cells_of_the_benchmark_scripts():
    from clue_drake.eval.report import signed_interval, sr_spl_cells

    figures = {"sr": 0.763, "sr_ci": (0.712, 0.808), "spl": 0.26, "spl_ci": (0.235, 0.286)}
    assert sr_spl_cells(figures) == "76.3 (71.2–80.8) | 26.0 (23.5–28.6)"
    assert signed_interval(0.045, (0.023, 0.067)) == "+4.5 (+2.3 to +6.7)"
    assert signed_interval(-0.003, (-0.03, 0.024)) == "-0.3 (-3.0 to +2.4)"
    assert signed_interval(float("nan"), (float("nan"), 0.01)) == "— (— to +1.0)"
