"""Benchmark report: Markdown tables and matplotlib plots from ``results.jsonl``.

SR, SPL, SoftSPL and DTG per method with 95% intervals (Wilson for SR, percentile
bootstrap for the others), paired comparisons of every method with the first one on
the episodes both ran (exact McNemar for SR, paired bootstrap for SPL), a per-target
table like the paper's Table III with each target's H, failure reasons, contacts per
episode and per 100 m driven with their intervals (and paired against the first method),
and per-stage wall time per tick beside the render time.

Total over its rows: all successes or failures, one episode, a method or target with
no runs, error rows without diagnostics all give a report and plots (a missing figure
is "—"), never an exception.
"""

from __future__ import annotations

import io
from collections import Counter
from pathlib import Path

import numpy as np

from clue_drake.eval.benchmark import RESULTS_FILE, is_number, last_run_note, read_results
from clue_drake.eval.metrics import (
    bootstrap_mean_interval,
    bootstrap_ratio_interval,
    bounded_mean,
    mcnemar_exact,
    paired_difference,
    wilson_interval,
)
from clue_drake.eval.provenance import load_folder_provenance
from clue_drake.eval.provenance import report_lines as provenance_lines
from clue_drake.util.io import atomic_write_bytes, atomic_write_text

# Failure categories as VLFM and ApexNav report them: name -> (end_reason, meaning).
# "missed target" is not an end reason: it takes the rows of the later three whose
# target was in view at some tick (``missed_target``, sim/episode.py); rows written
# before sightings were recorded keep their end reason.
FAILURES = {
    "false positive": ("false_positive", "stopped away from every target instance"),
    "missed target": ("missed_target", "a target was in view (ground truth) but the agent never stopped at it"),
    "out of steps": ("timeout", "the step budget ran out, no target ever in view"),
    "no frontier": ("no_frontier", "nothing left to explore, no target ever in view"),
    "stuck": ("stuck", "the path follower gave up, no target ever in view"),
    "error": ("error", "the run crashed"),
}


def failure_reason(row: dict) -> str:
    """The row's category key in :data:`FAILURES` (or "success", or an unknown end reason)."""
    return "missed_target" if row.get("missed_target") else row["end_reason"]


def _pct(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{100 * x:.1f}"


def _signed(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{100 * x:+.1f}"


def _signed_num(x: float, digits: int = 2) -> str:
    return "—" if not np.isfinite(x) else f"{x:+.{digits}f}"


def _num(x: float, digits: int) -> str:
    return "—" if not np.isfinite(x) else f"{x:.{digits}f}"


def _p_cell(p: float) -> str:
    """A p-value to three decimals, "< 0.001" below what they show."""
    return "< 0.001" if p < 0.0005 else _num(p, 3)


def p_text(p: float) -> str:
    """A test's p-value as a sentence writes it: "p = 0.032", "p < 0.001"."""
    cell = _p_cell(p)
    return f"p {cell}" if cell.startswith("<") else f"p = {cell}"


def _span(interval, fmt=_pct) -> str:
    """A (low, high) interval as "low–high", each bound written by ``fmt``."""
    return f"{fmt(interval[0])}–{fmt(interval[1])}"


def sr_spl_cells(figures: dict) -> str:
    """One method's SR and SPL with their intervals, as two table cells ("76.3 (71.2–80.8)
    | 26.0 (23.5–28.6)"): ``figures`` is its :func:`summarize` entry."""
    return (f"{_pct(figures['sr'])} ({_span(figures['sr_ci'])}) "
            f"| {_pct(figures['spl'])} ({_span(figures['spl_ci'])})")


def signed_interval(difference: float, interval) -> str:
    """A paired difference (a fraction) and its interval in points: "+4.5 (+2.3 to +6.7)"."""
    return f"{_signed(difference)} ({_signed(interval[0])} to {_signed(interval[1])})"


def summarize(rows: list[dict], methods=()) -> dict:
    """Per-method aggregate figures (fractions, not percent); each of ``methods`` is
    present even without rows (n = 0, NaN figures)."""
    by_method = {m: [] for m in methods}
    for r in rows:
        by_method.setdefault(r["method"], []).append(r)
    out = {}
    for method, rs in by_method.items():
        s = np.array([r["success"] for r in rs], dtype=float)
        spl = np.array([r["spl"] for r in rs], dtype=float)
        soft_spl = np.array([r["soft_spl"] for r in rs], dtype=float)
        # An unreachable end (inf) counts as 1 km so the mean stays finite.
        dtg = np.array([min(r["distance_to_goal"], 1e3) for r in rs], dtype=float)
        out[method] = {
            "n": len(rs),
            "sr": bounded_mean(s), "sr_ci": wilson_interval(int(s.sum()), len(rs)),
            "spl": bounded_mean(spl), "spl_ci": bootstrap_mean_interval(spl, seed=0),
            "soft_spl": bounded_mean(soft_spl), "soft_spl_ci": bootstrap_mean_interval(soft_spl, seed=0),
            "dtg": bounded_mean(dtg), "dtg_ci": bootstrap_mean_interval(dtg, seed=0),
            "steps": bounded_mean([r["steps"] for r in rs]),
        }
    return out


def paired_comparisons(rows: list[dict], methods: list[str]) -> list[dict]:
    """Each of ``methods[1:]`` against ``methods[0]`` on the episodes both ran: n, the
    SR difference with the discordant counts and McNemar's exact p, and the SPL
    difference with its paired 95% interval (fractions, reference minus other)."""
    if not methods:
        return []
    by = {}
    for r in rows:
        by.setdefault(r["method"], {})[r["episode_id"]] = r
    ref = methods[0]
    out = []
    for m in methods[1:]:
        common = sorted(set(by.get(ref, {})) & set(by.get(m, {})))
        a = [by[ref][e] for e in common]
        b = [by[m][e] for e in common]
        only_ref, only_other, p = mcnemar_exact([r["success"] for r in a], [r["success"] for r in b])
        d_sr = paired_difference([r["success"] for r in a], [r["success"] for r in b])
        d_spl = paired_difference([r["spl"] for r in a], [r["spl"] for r in b])
        out.append({"reference": ref, "method": m, "n": len(common), "d_sr": d_sr[0],
                    "only_reference": only_ref, "only_method": only_other, "mcnemar_p": p,
                    "d_spl": d_spl[0], "d_spl_ci": d_spl[1:]})
    return out


def contact_summary(rows: list[dict], methods: list[str]) -> list[dict]:
    """Per method, over its rows that record contacts and path length: contacts per
    episode (bootstrap 95% interval), the share of episodes with a contact, contacts per
    100 m driven (a ratio of sums, its bootstrap resampling episodes) and, for
    ``methods[1:]``, the paired difference ``methods[0]`` minus it per episode on the
    episodes both recorded."""
    driven = {m: {r["episode_id"]: r for r in rows if r["method"] == m
                  and is_number(r.get("contacts")) and is_number(r.get("path_length"))} for m in methods}
    out = []
    for m in methods:
        rs = list(driven[m].values())
        contacts = [r["contacts"] for r in rs]
        per_m = bootstrap_ratio_interval(contacts, [r["path_length"] for r in rs], seed=0)
        entry = {"method": m, "n": len(rs), "per_episode": bounded_mean(contacts),
                 "with_contact": bounded_mean([x > 0 for x in contacts]),
                 "per_episode_ci": bootstrap_mean_interval(contacts, seed=0),
                 "per_100m": 100 * per_m[0], "per_100m_ci": (100 * per_m[1], 100 * per_m[2])}
        if m != methods[0]:
            common = sorted(set(driven[methods[0]]) & set(driven[m]))
            d = paired_difference([driven[methods[0]][e]["contacts"] for e in common],
                                  [driven[m][e]["contacts"] for e in common])
            entry |= {"n_shared": len(common), "d_per_episode": d[0], "d_per_episode_ci": d[1:]}
        out.append(entry)
    return out


def _median(values) -> float:
    return float(np.median(values)) if len(values) else float("nan")


def _error_bars(vals: np.ndarray, ci: np.ndarray) -> np.ndarray:
    """Non-negative [below, above] bar lengths; none where a figure is missing."""
    return np.nan_to_num(np.clip([vals - ci[:, 0], ci[:, 1] - vals], 0.0, None))


def write_report(out_dir, *, title: str = "clue-drake benchmark", notes: str | None = None,
                 methods=(), reference: str | None = None) -> Path:
    """Writes ``report.md`` and its plots into ``out_dir``; returns the report path.
    ``notes``: a paragraph under the title; by default the throughput of the last run on
    file (``last_run.json``, :func:`~clue_drake.eval.benchmark.last_run_note`).
    ``methods`` (those a benchmark ran) are listed even when they have no rows.
    ``reference``: the method listed first and compared with the others (paired
    comparisons); by default ``clue`` where it ran, else the first by name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    if not (out_dir / RESULTS_FILE).is_file():
        raise ValueError(f"{out_dir / RESULTS_FILE}: no results file to report")
    rows = read_results(out_dir)
    if notes is None:
        notes = last_run_note(out_dir)
    summary = summarize(rows, methods)
    if reference is None:
        reference = "clue" if "clue" in summary else min(summary, default=None)
    elif reference not in summary:
        raise ValueError(f"{out_dir / RESULTS_FILE}: reference method {reference!r} has no rows "
                         f"(methods: {', '.join(sorted(summary)) or 'none'})")
    methods = sorted(summary, key=lambda m: (m != reference, m))
    lines = [f"# {title}", ""]
    if notes:
        lines += [notes, ""]
    sources = Counter(r.get("furnishing_source", "?") for r in rows)
    # A seed names a house only with its size preset; a house file is its own house.
    houses = len({(r["house_seed"], r.get("house_size", "small"), r.get("house_file", ""))
                  for r in rows})
    episodes = len({r["episode_id"] for r in rows})
    lines += [f"{episodes} episodes in {houses} houses (furnished from: "
              + ", ".join(f"{k} ({v} runs)" for k, v in sources.items()) + "); "
              f"{len(rows)} (episode, method) runs.", ""]
    lines += pair_time_lines(rows)
    lines += provenance_lines(rows, load_folder_provenance(out_dir))

    lines += ["## Success rate, SPL, SoftSPL and distance to goal (95% intervals)", "",
              "| method | n | SR % | SR 95% CI | SPL % | SPL 95% CI | SoftSPL % | SoftSPL 95% CI "
              "| DTG m | DTG 95% CI | steps |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in methods:
        s = summary[m]
        lines.append(f"| {m} | {s['n']} | {_pct(s['sr'])} | {_span(s['sr_ci'])} "
                     f"| {_pct(s['spl'])} | {_span(s['spl_ci'])} "
                     f"| {_pct(s['soft_spl'])} | {_span(s['soft_spl_ci'])} "
                     f"| {_num(s['dtg'], 2)} | {_span(s['dtg_ci'], lambda x: _num(x, 2))} "
                     f"| {_num(s['steps'], 0)} |")

    comparisons = paired_comparisons(rows, methods)
    if comparisons:
        lines += ["", f"## Paired comparisons with {methods[0]} (same episodes)", "",
                  f"Differences are {methods[0]} minus the other method, in points. SR: the episodes only one "
                  "of the two succeeded on, and the exact McNemar test on them; SPL: paired bootstrap "
                  "(episodes resampled together).", "",
                  f"| method | n shared | ΔSR | {methods[0]} only / other only | McNemar p "
                  "| ΔSPL | ΔSPL 95% CI |", "|---|---|---|---|---|---|---|"]
        for c in comparisons:
            lines.append(f"| {c['method']} | {c['n']} | {_signed(c['d_sr'])} | {c['only_reference']} / "
                         f"{c['only_method']} | {_p_cell(c['mcnemar_p'])} | {_signed(c['d_spl'])} "
                         f"| {_signed(c['d_spl_ci'][0])} to {_signed(c['d_spl_ci'][1])} |")

    def target_entropy(t):
        # Error rows carry no entropy; a target with none sorts last.
        return bounded_mean([r["entropy"] for r in rows if r["target"] == t and "entropy" in r])

    targets = sorted({r["target"] for r in rows}, key=lambda t: (
        not np.isfinite(target_entropy(t)), np.nan_to_num(target_entropy(t)), t))
    lines += ["", "## Success rate by target (like the paper's Table III)", "",
              "| target (episodes) | H | " + " | ".join(methods) + " |",
              "|---|---|" + "---|" * len(methods)]
    per_target = {}
    for t in targets:
        cells = []
        for m in methods:
            rs = [r for r in rows if r["target"] == t and r["method"] == m]
            per_target[(t, m)] = bounded_mean([r["success"] for r in rs])
            cells.append(_pct(per_target[(t, m)]))
        n_ep = len({r["episode_id"] for r in rows if r["target"] == t})
        lines.append(f"| {t} ({n_ep}) | {_num(target_entropy(t), 3)} | " + " | ".join(cells) + " |")

    lines += ["", "## Why episodes failed (VLFM's and ApexNav's categories), and contacts", "",
              "Share of each method's episodes, in %. " + "; ".join(
                  f"{name}: {why}" for name, (_, why) in FAILURES.items()) + ".", "",
              "| method | n | success | " + " | ".join(FAILURES) + " | other "
              "| contacts / episode | episodes with a contact | contacts / 100 m driven |",
              "|---|---|---|" + "---|" * (len(FAILURES) + 4)]
    # Per metre as well as per episode: a method that drives less meets fewer things.
    contacts = {c["method"]: c for c in contact_summary(rows, methods)}
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        c = Counter(failure_reason(r) for r in rs)
        known = {"success"} | {reason for reason, _ in FAILURES.values()}
        share = [bounded_mean([failure_reason(r) == reason for r in rs]) for reason, _ in FAILURES.values()]
        hits = contacts[m]
        lines.append(f"| {m} | {len(rs)} | {_pct(bounded_mean([r['success'] for r in rs]))} | "
                     + " | ".join(_pct(x) for x in share)
                     + f" | {sum(v for k, v in c.items() if k not in known)} "
                     f"| {_num(hits['per_episode'], 2)} | {_pct(hits['with_contact'])} | {_num(hits['per_100m'], 2)} |")
    if any(c["n"] for c in contacts.values()):
        lines += ["", "## Contacts (95% intervals)", "",
                  "Ticks in contact with the house, over the runs that record them. Per episode: "
                  "percentile bootstrap over episodes; per 100 m driven: all contacts over all metres, "
                  f"episodes resampled whole; paired: {methods[0]} minus the other method on the episodes "
                  "both ran (paired bootstrap).", "",
                  f"| method | n | contacts / episode | 95% CI | contacts / 100 m driven | 95% CI "
                  f"| n shared | Δ contacts / episode ({methods[0]} − other) | Δ 95% CI |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for c in contacts.values():
            paired = (f"| {c['n_shared']} | {_signed_num(c['d_per_episode'])} | "
                      f"{_signed_num(c['d_per_episode_ci'][0])} to {_signed_num(c['d_per_episode_ci'][1])} |"
                      if "n_shared" in c else "| — | — | — |")
            lines.append(f"| {c['method']} | {c['n']} | {_num(c['per_episode'], 2)} "
                         f"| {_span(c['per_episode_ci'], lambda x: _num(x, 2))} | {_num(c['per_100m'], 2)} "
                         f"| {_span(c['per_100m_ci'], lambda x: _num(x, 2))} " + paired)
    unsighted = sum("missed_target" not in r for r in rows if r["end_reason"] != "error")
    if unsighted:
        lines += ["", f"{unsighted} runs predate sightings (no `missed_target` field): "
                  "their missed targets count under their end reason."]
    if len({summary[m]["n"] for m in methods}) > 1:
        lines += ["", "**Warning: the methods ran on different numbers of episodes ("
                  + ", ".join(f"{m} {summary[m]['n']}" for m in methods)
                  + "); compare them on the episodes they share.**"]

    costed = [r for r in rows if "verify_views" in r]
    if costed:
        lines += ["", "## Verification cost (mean per episode; decisions summed)", "",
                  "views: viewpoints a view was taken from; on the way: views taken where the way to a "
                  "viewpoint passed another; other range: views taken at another range for want of "
                  "another bearing; single view: a lone agreeing view deferred for want of a "
                  "second; right: accept/reject decisions the ground truth bears out.", "",
                  "| method | n | views | VERIFY ticks | VERIFY m | accept / reject / defer | single view "
                  "| on the way | other range | right |", "|---|---|---|---|---|---|---|---|---|---|"]
        for m in methods:
            rs = [r for r in costed if r["method"] == m]
            total = {k: sum(r.get(f"verify_{k}", 0) for r in rs)
                     for k in ("accept", "reject", "defer", "single_view", "view_on_the_way", "view_another_range",
                               "right")}
            lines.append(f"| {m} | {len(rs)} | {_num(bounded_mean([r['verify_views'] for r in rs]), 2)} "
                         f"| {_num(bounded_mean([r['verify_ticks'] for r in rs]), 1)} "
                         f"| {_num(bounded_mean([r['verify_metres'] for r in rs]), 2)} "
                         f"| {total['accept']} / {total['reject']} / {total['defer']} | {total['single_view']} "
                         f"| {total['view_on_the_way']} | {total['view_another_range']} "
                         f"| {total['right']} of {total['accept'] + total['reject']} |")

    stages = sorted({k for r in rows for k in r.get("stage_ms", {})})
    if stages:
        lines += ["", "## Wall time per tick (median over runs, ms)", "",
                  "| method | " + " | ".join(stages) + " |", "|---|" + "---|" * len(stages)]
        for m in methods:
            rs = [r for r in rows if r["method"] == m]
            lines.append(f"| {m} | " + " | ".join(_num(_median(
                [r['stage_ms'][k] for r in rs if k in r.get('stage_ms', {})]), 1)
                for k in stages) + " |")

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    x = np.arange(len(methods))
    for ax, key, label in ((axes[0], "sr", "SR %"), (axes[1], "spl", "SPL %")):
        vals = np.array([summary[m][key] for m in methods]) * 100
        ci = np.array([summary[m][f"{key}_ci"] for m in methods]).reshape(-1, 2) * 100
        ax.bar(x, np.nan_to_num(vals), yerr=_error_bars(vals, ci), capsize=4, color="#4c78a8")
        ax.set_xticks(x, [f"{m} (n={summary[m]['n']})" for m in methods], rotation=30, ha="right")
        ax.set_ylabel(label)
        ax.set_ylim(0, 100)
        ax.set_title(f"{label.split()[0]} per method, 95% intervals", fontsize=10)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    _save_figure(plt, fig, out_dir / "sr_spl.png")

    fig, ax = plt.subplots(figsize=(10, 4.2))
    width = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        ax.bar(np.arange(len(targets)) + i * width,
               [100 * np.nan_to_num(per_target[(t, m)]) for t in targets], width, label=m)
    n_episodes = {t: len({r["episode_id"] for r in rows if r["target"] == t}) for t in targets}
    ax.set_xticks(np.arange(len(targets)) + 0.4 - width / 2,
                  [f"{t}\n(n={n_episodes[t]})" for t in targets])
    _save_percent_plot(plt, fig, ax, "SR %", f"{title}: success rate by target (targets by entropy H, low to high)",
                       out_dir / "sr_by_target.png")

    _plot_failures(plt, rows, methods, title, out_dir / "failures.png")
    _plot_sr_vs_entropy(plt, per_target, targets, target_entropy, methods, title, out_dir / "sr_vs_entropy.png")
    _plot_spl_vs_distance(plt, rows, methods, title, out_dir / "spl_vs_distance.png")
    lines += ["", "![SR and SPL](sr_spl.png)", "", "![SR by target](sr_by_target.png)", "",
              "![SR by target against H](sr_vs_entropy.png)", "", "![Why episodes failed](failures.png)", "",
              "![SPL by start distance](spl_vs_distance.png)", ""]
    path = out_dir / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def _plot_failures(plt, rows, methods, title, path) -> None:
    """Stacked shares of each method's episodes by outcome (success, then FAILURES)."""
    fig, ax = plt.subplots(figsize=(8, 4.2))
    categories = [("success", "success")] + [(name, reason) for name, (reason, _) in FAILURES.items()]
    bottom = np.zeros(len(methods))
    for name, reason in categories:
        share = np.array([np.nan_to_num(bounded_mean([failure_reason(r) == reason
                                                       for r in rows if r["method"] == m])) * 100
                          for m in methods])
        ax.bar(np.arange(len(methods)), share, bottom=bottom, label=name)
        bottom += share
    n = Counter(r["method"] for r in rows)
    ax.set_xticks(np.arange(len(methods)), [f"{m} (n={n[m]})" for m in methods], rotation=30, ha="right")
    _save_percent_plot(plt, fig, ax, "% of episodes", f"{title}: how episodes ended", path)


def _plot_sr_vs_entropy(plt, per_target, targets, target_entropy, methods, title, path) -> None:
    """Each method's SR per target against the target's entropy H (Table III's question)."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    h = [target_entropy(t) for t in targets]
    for m in methods:
        sr = [100 * per_target[(t, m)] for t in targets]
        keep = [i for i in range(len(targets)) if np.isfinite(h[i]) and np.isfinite(sr[i])]
        ax.plot([h[i] for i in keep], [sr[i] for i in keep], marker="o", label=m)
    for t, ht in zip(targets, h):
        if np.isfinite(ht):
            ax.annotate(t, (ht, 2), fontsize=7, rotation=90, va="bottom", ha="center")
    ax.set_xlabel("target entropy H (normalised)")
    _save_percent_plot(plt, fig, ax, "SR %", f"{title}: success rate by target against H", path)


def _plot_spl_vs_distance(plt, rows, methods, title, path) -> None:
    """Mean SPL per method in bins of the start's geodesic distance to the goal."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    placed = [r for r in rows if np.isfinite(r.get("start_distance", np.nan))]
    distances = np.array([r["start_distance"] for r in placed])
    edges = np.unique(np.quantile(distances, np.linspace(0, 1, 6))) if distances.size else np.array([])
    for m in methods:
        rs = [r for r in placed if r["method"] == m]
        if len(edges) < 2 or not rs:
            continue
        d = np.array([r["start_distance"] for r in rs])
        spl = np.array([r["spl"] for r in rs])
        b = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, len(edges) - 2)
        centres = [(edges[i] + edges[i + 1]) / 2 for i in range(len(edges) - 1) if (b == i).any()]
        means = [100 * spl[b == i].mean() for i in range(len(edges) - 1) if (b == i).any()]
        ax.plot(centres, means, marker="o", label=m)
    ax.set_xlabel("start distance to the goal (geodesic, m; bins of equal count)")
    _save_percent_plot(plt, fig, ax, "SPL %", f"{title}: SPL by start distance", path)


def _save_percent_plot(plt, fig, ax, ylabel: str, title: str, path) -> None:
    """Finishes a plot whose y axis is a percentage (0-100) and writes it to ``path``,
    with the legend right of the axes, so it never hides a bar (none when nothing is
    drawn)."""
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    fig.tight_layout()
    _save_figure(plt, fig, path)


def pair_time_lines(rows: list[dict]) -> list[str]:
    """How long the runs on file took, on what: the pairs' own times (``run_s``, each in its
    worker) summed per machine, for a benchmark run over several sessions or machines
    (the "Last run" line covers only the last invocation). None without ``run_s``."""
    per_machine: dict[str, list[float]] = {}
    for r in rows:
        if "run_s" in r:
            machine = (r.get("provenance") or {}).get("machine") or {}
            name = f"{machine.get('host', 'unknown host')}, {machine.get('cpus', '?')} CPUs"
            per_machine.setdefault(name, []).append(float(r["run_s"]))
    if not per_machine:
        return []
    total = sum(sum(t) for t in per_machine.values())
    return [f"Pair time on file: {total / 3600:.1f} h, the pairs' own times summed (wall time is "
            "this over the workers that ran them at once): "
            + "; ".join(f"{name}: {sum(t) / 3600:.1f} h over {len(t)} run{'s' if len(t) != 1 else ''}"
                        for name, t in sorted(per_machine.items())) + ".", ""]


def _save_figure(plt, fig, path) -> None:
    """Writes ``fig`` as a PNG at ``path`` in one atomic replace (a killed report leaves
    the previous plot, never a torn one) and closes it."""
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, png.getvalue())
