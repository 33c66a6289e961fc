"""Benchmark report: Markdown tables and matplotlib plots from ``results.jsonl``.

SR and SPL per method with 95% intervals (Wilson for SR, percentile bootstrap for
SPL), a per-target table like the paper's Table III with each target's H, failure
reasons, and per-stage wall time per tick beside the render time.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from clue_drake.eval.benchmark import read_results
from clue_drake.eval.metrics import bootstrap_mean_interval, wilson_interval
from clue_drake.util.io import atomic_write_text


def _pct(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{100 * x:.1f}"


def summarize(rows: list[dict]) -> dict:
    """Per-method aggregate figures (fractions, not percent)."""
    by_method = defaultdict(list)
    for r in rows:
        by_method[r["method"]].append(r)
    out = {}
    for method, rs in by_method.items():
        s = np.array([r["success"] for r in rs], dtype=float)
        spl = np.array([r["spl"] for r in rs], dtype=float)
        out[method] = {
            "n": len(rs),
            "sr": float(s.mean()), "sr_ci": wilson_interval(int(s.sum()), len(rs)),
            "spl": float(spl.mean()), "spl_ci": bootstrap_mean_interval(spl, seed=0),
            "soft_spl": float(np.mean([r["soft_spl"] for r in rs])),
            "dtg": float(np.mean([min(r["distance_to_goal"], 1e3) for r in rs])),
            "steps": float(np.mean([r["steps"] for r in rs])),
        }
    return out


def write_report(out_dir, *, title: str = "clue-drake benchmark", notes: str = "") -> Path:
    """Writes ``report.md`` and its plots into ``out_dir``; returns the report path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    rows = read_results(out_dir)
    if not rows:
        raise ValueError(f"{out_dir / 'results.jsonl'}: no results to report")
    summary = summarize(rows)
    methods = sorted(summary, key=lambda m: (m != "clue", m))
    lines = [f"# {title}", ""]
    if notes:
        lines += [notes, ""]
    sources = Counter(r.get("furnishing_source", "?") for r in rows)
    houses = len({r["house_seed"] for r in rows})
    episodes = len({r["episode_id"] for r in rows})
    lines += [f"{episodes} episodes in {houses} generated houses (furnished from: "
              + ", ".join(f"{k} ({v} runs)" for k, v in sources.items()) + "); "
              f"{len(rows)} (episode, method) runs.", ""]

    lines += ["## Success rate and SPL (95% intervals)", "",
              "| method | n | SR % | SR 95% CI | SPL % | SPL 95% CI | SoftSPL % | DTG m | steps |",
              "|---|---|---|---|---|---|---|---|---|"]
    for m in methods:
        s = summary[m]
        lines.append(f"| {m} | {s['n']} | {_pct(s['sr'])} | {_pct(s['sr_ci'][0])}–{_pct(s['sr_ci'][1])} "
                     f"| {_pct(s['spl'])} | {_pct(s['spl_ci'][0])}–{_pct(s['spl_ci'][1])} "
                     f"| {_pct(s['soft_spl'])} | {s['dtg']:.2f} | {s['steps']:.0f} |")

    targets = sorted({r["target"] for r in rows}, key=lambda t: np.mean(
        [r.get("entropy", np.nan) for r in rows if r["target"] == t]))
    lines += ["", "## Success rate by target (like the paper's Table III)", "",
              "| target (episodes) | H | " + " | ".join(methods) + " |",
              "|---|---|" + "---|" * len(methods)]
    per_target = {}
    for t in targets:
        cells = []
        for m in methods:
            rs = [r for r in rows if r["target"] == t and r["method"] == m]
            sr = np.mean([r["success"] for r in rs]) if rs else np.nan
            per_target[(t, m)] = sr
            cells.append(_pct(sr))
        n_ep = len({r["episode_id"] for r in rows if r["target"] == t})
        h = np.mean([r.get("entropy", np.nan) for r in rows if r["target"] == t])
        lines.append(f"| {t} ({n_ep}) | {h:.3f} | " + " | ".join(cells) + " |")

    lines += ["", "## Why episodes ended", "",
              "| method | " + " | ".join(reasons := sorted({r['end_reason'] for r in rows})) + " |",
              "|---|" + "---|" * len(reasons)]
    for m in methods:
        c = Counter(r["end_reason"] for r in rows if r["method"] == m)
        lines.append(f"| {m} | " + " | ".join(str(c.get(k, 0)) for k in reasons) + " |")

    stages = sorted({k for r in rows for k in r.get("stage_ms", {})})
    if stages:
        lines += ["", "## Wall time per tick (median over runs, ms)", "",
                  "| method | " + " | ".join(stages) + " |", "|---|" + "---|" * len(stages)]
        for m in methods:
            rs = [r for r in rows if r["method"] == m]
            lines.append(f"| {m} | " + " | ".join(
                f"{np.median([r['stage_ms'][k] for r in rs if k in r.get('stage_ms', {})]):.1f}"
                for k in stages) + " |")

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    x = np.arange(len(methods))
    for ax, key, label in ((axes[0], "sr", "SR %"), (axes[1], "spl", "SPL %")):
        vals = np.array([summary[m][key] for m in methods]) * 100
        ci = np.array([summary[m][f"{key}_ci"] for m in methods]) * 100
        ax.bar(x, vals, yerr=[vals - ci[:, 0], ci[:, 1] - vals], capsize=4, color="#4c78a8")
        ax.set_xticks(x, methods, rotation=30, ha="right")
        ax.set_ylabel(label)
        ax.set_ylim(0, 100)
    fig.tight_layout()
    fig.savefig(out_dir / "sr_spl.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, 3.8))
    width = 0.8 / len(methods)
    for i, m in enumerate(methods):
        ax.bar(np.arange(len(targets)) + i * width,
               [100 * per_target[(t, m)] for t in targets], width, label=m)
    ax.set_xticks(np.arange(len(targets)) + 0.4 - width / 2, targets)
    ax.set_ylabel("SR %")
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(out_dir / "sr_by_target.png", dpi=110)
    plt.close(fig)

    lines += ["", "![SR and SPL](sr_spl.png)", "", "![SR by target](sr_by_target.png)", ""]
    path = out_dir / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path
