"""Issue 14's geodesic object cues on a hm3d_600 rerun: clue with ``geodesic.yaml``
(``geodesic/``) against clue's own rows in ``main/`` (the paper's Euclidean spread) on
the episodes both ran, with the paired tests (exact McNemar for SR, paired bootstrap for
SPL), what a run costs and per target SR: how the geodesic figures of
benchmarks/README.md were computed.

    python benchmarks/hm3d_600/geodesic_table.py [FOLDER]

FOLDER: a rerun's folder holding geodesic/ and main/, e.g. benchmarks/hm3d_600_8c42a68.
"""

import statistics
import sys
from pathlib import Path

from clue_drake.eval.benchmark import is_error, read_results
from clue_drake.eval.metrics import bounded_mean
from clue_drake.eval.report import contact_summary, p_text, paired_comparisons, signed_interval, sr_spl_cells, summarize

SPREADS = {"euclidean": "main", "geodesic": "geodesic"}


def main(folder: str) -> None:
    here = Path(folder)
    # Each row is labelled with its spread so the paired tests pair the two runs of an episode.
    rows = [dict(r, method=spread) for spread, sub in SPREADS.items()
            for r in read_results(here / sub) if r["method"] == "clue"]
    episodes = set.intersection(*({r["episode_id"] for r in rows if r["method"] == s} for s in SPREADS))
    if not episodes:
        sys.exit(f"{here}: no episode that clue ran in both {' and '.join(SPREADS.values())}")
    rows = [r for r in rows if r["episode_id"] in episodes]
    summary = summarize(rows, list(SPREADS))
    contacts = {c["method"]: c["per_episode"] for c in contact_summary(rows, list(SPREADS))}
    print(f"{len(episodes)} episodes\n\n| spread | SR % (95% CI) | SPL % (95% CI) | steps | path m | VERIFY m "
          "| contacts / episode | `semantic_fusion` ms / tick (median over the pairs it ran in) | s per pair |\n"
          "|---|---|---|---|---|---|---|---|---|")
    for spread in SPREADS:
        f = summary[spread]
        mine = [r for r in rows if r["method"] == spread and not is_error(r)]
        # A short episode can end before the fusion first runs: it has no such stage time.
        fusion_ms = [r["stage_ms"]["semantic_fusion"] for r in mine if "semantic_fusion" in r["stage_ms"]]
        print(f"| {spread} | {sr_spl_cells(f)} "
              f"| {f['steps']:.0f} | {statistics.mean(r['path_length'] for r in mine):.1f} "
              f"| {statistics.mean(r['verify_metres'] for r in mine):.2f} | {contacts[spread]:.2f} "
              f"| {statistics.median(fusion_ms):.1f} "
              f"| {statistics.mean(r['run_s'] for r in mine):.0f} |")
    (c,) = paired_comparisons(rows, ["geodesic", "euclidean"])
    by = {(r["episode_id"], r["method"]): r for r in rows}
    changed = [e for e in episodes if (by[e, "geodesic"]["steps"], by[e, "geodesic"]["success"])
               != (by[e, "euclidean"]["steps"], by[e, "euclidean"]["success"])]
    higher = sum(by[e, "geodesic"]["spl"] > by[e, "euclidean"]["spl"] for e in changed)
    lower = sum(by[e, "geodesic"]["spl"] < by[e, "euclidean"]["spl"] for e in changed)
    print(f"\ngeodesic − euclidean: SR {100 * c['d_sr']:+.1f} points ({c['only_reference']} episodes only "
          f"geodesic succeeded on, {c['only_method']} only euclidean; exact McNemar {p_text(c['mcnemar_p'])}), "
          f"SPL {signed_interval(c['d_spl'], c['d_spl_ci'])}; {len(changed)} episodes changed "
          f"(steps or success; {higher} with a higher SPL, {lower} lower)")
    print("\n| target | n | euclidean SR % | geodesic SR % |\n|---|---|---|---|")
    for target in sorted({r["target"] for r in rows}):
        sr = {s: [r["success"] for r in rows if r["method"] == s and r["target"] == target] for s in SPREADS}
        print(f"| {target} | {len(sr['geodesic'])} | {100 * bounded_mean(sr['euclidean']):.1f} "
              f"| {100 * bounded_mean(sr['geodesic']):.1f} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    main(sys.argv[1])
