"""SR and SPL per method, and paired differences between methods on the same episodes,
from benchmark folders (one per method and house kind): how the figures of
benchmarks/README.md ("adaptation_16") were computed.

    python benchmarks/adaptation_16/paired.py FOLDER[=LABEL]...   (each holding results.jsonl)

A run is named by its method, or by LABEL where given (LABEL/method for a folder of
several methods): two folders of the same method (e.g. a threshold at two values) need
labels, else their rows would be the same run.
"""

import sys
from collections import defaultdict

import numpy as np

from clue_drake.eval.benchmark import read_results
from clue_drake.eval.metrics import bootstrap_mean_interval, bounded_mean, mcnemar_exact, wilson_interval
from clue_drake.eval.report import p_text


def load_runs(arguments: list[str]) -> dict[tuple[str, str], dict[str, dict]]:
    """(furnishing source, run name) -> episode id -> row, from FOLDER[=LABEL] arguments."""
    runs = defaultdict(dict)
    origin = {}  # (source, name, episode id) -> folder, to refuse a silent overwrite
    for argument in arguments:
        folder, _, label = argument.partition("=")
        rows = read_results(folder)
        several = len({r["method"] for r in rows}) > 1
        for r in rows:
            name = f"{label}/{r['method']}" if label and several else label or r["method"]
            source = r.get("furnishing_source", "?")
            key = (source, name, r["episode_id"])
            if key in origin:
                raise SystemExit(f"{folder}: episode {r['episode_id']!r} of run {name!r} is also in "
                                 f"{origin[key]}; name the folders' runs apart as FOLDER=LABEL")
            origin[key] = folder
            runs[source, name][r["episode_id"]] = r
    return runs


def main(arguments: list[str]) -> None:
    runs = load_runs(arguments)
    for (source, method), rows in sorted(runs.items()):
        sr = [r["success"] for r in rows.values()]
        spl = [r["spl"] for r in rows.values()]
        lo, hi = wilson_interval(int(sum(sr)), len(sr))
        slo, shi = bootstrap_mean_interval(spl)
        print(f"{source:26s} {method:14s} n={len(sr):2d}  SR {100 * bounded_mean(sr):5.1f} "
              f"({100 * lo:.1f}-{100 * hi:.1f})  SPL {100 * bounded_mean(spl):5.1f} ({100 * slo:.1f}-{100 * shi:.1f})")
    for source in sorted({s for s, _ in runs}):
        methods = sorted(m for s, m in runs if s == source)
        for i, a in enumerate(methods):
            for b in methods[i + 1:]:
                common = sorted(set(runs[source, a]) & set(runs[source, b]))
                if not common:
                    continue
                for metric in ("success", "spl"):
                    d = np.array([runs[source, a][e][metric] - runs[source, b][e][metric] for e in common])
                    lo, hi = bootstrap_mean_interval(d)
                    tests = ""
                    if metric == "success":
                        only_a, only_b, p = mcnemar_exact([runs[source, a][e]["success"] for e in common],
                                                          [runs[source, b][e]["success"] for e in common])
                        tests = f"; won {only_a} / {only_b}, exact McNemar {p_text(p)}"
                    print(f"{source:26s} {a} - {b}: {metric} {100 * d.mean():+5.1f} points "
                          f"(paired 95% bootstrap {100 * lo:+.1f} to {100 * hi:+.1f}, n={len(common)}{tests})")


if __name__ == "__main__":
    main(sys.argv[1:])
