"""Tables II and III on hm3d_600: the ablation presets (``ablations/``) and clue, apexnav,
vlfm (``main/``) on the episodes all five ablation presets have run, with paired tests of
clue against each (exact McNemar for SR, paired bootstrap for SPL) and contacts per
episode, in the layout benchmarks/README.md quotes, then per target its
entropy H and each cue's SR gain over ``target_only`` (Table III): how the figures of
benchmarks/README.md ("hm3d_600", the ablations) were computed.

    python benchmarks/hm3d_600/ablation_table.py [FOLDER]

FOLDER: a rerun's folder holding ablations/ and main/ as here (default: this one).
"""

import sys
from pathlib import Path

from clue_drake.eval.benchmark import read_results
from clue_drake.eval.metrics import bootstrap_mean_interval, bounded_mean, wilson_interval
from clue_drake.eval.report import p_text, paired_comparisons
from clue_drake.knowledge.loader import KnowledgeBase

ABLATIONS = ["target_only", "rooms_only", "objects_only", "fixed_05_05", "clue_apexnav_switch"]
PEERS = ["clue", "apexnav", "vlfm"]


def main() -> None:
    here = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    # As in the reports, a pair whose last row is an error counts as a failure.
    ablations = [r for r in read_results(here / "ablations") if r["method"] in ABLATIONS]
    peers = [r for r in read_results(here / "main") if r["method"] in PEERS]
    episodes = set.intersection(*({r["episode_id"] for r in ablations if r["method"] == m} for m in ABLATIONS))
    rows = [r for r in ablations + peers if r["episode_id"] in episodes]
    comparisons = {c["method"]: c for c in paired_comparisons(rows, ["clue", *ABLATIONS, "apexnav", "vlfm"])}
    print(f"{len(episodes)} episodes\n\n| method | SR % (95% CI) | SPL % (95% CI) | clue − it: SR points "
          "(clue only / it only, McNemar p) | SPL points (95% CI) | contacts / episode |\n|---|---|---|---|---|---|")
    for m in ["clue", *ABLATIONS, "apexnav", "vlfm"]:
        mine = [r for r in rows if r["method"] == m]
        sr, spl = [r["success"] for r in mine], [r["spl"] for r in mine]
        lo, hi = wilson_interval(int(sum(sr)), len(sr))
        slo, shi = bootstrap_mean_interval(spl)
        paired = " | "
        if m in comparisons:
            c = comparisons[m]
            dlo, dhi = c["d_spl_ci"]
            paired = (f"{100 * c['d_sr']:+.1f} ({c['only_reference']} / {c['only_method']}, "
                      f"{p_text(c['mcnemar_p'])}) | {100 * c['d_spl']:+.1f} ({100 * dlo:+.1f} to {100 * dhi:+.1f})")
        print(f"| {m} | {100 * bounded_mean(sr):.1f} ({100 * lo:.1f}–{100 * hi:.1f}) "
              f"| {100 * bounded_mean(spl):.1f} ({100 * slo:.1f}–{100 * shi:.1f}) | {paired} "
              f"| {sum(r['contacts'] for r in mine) / len(mine):.2f} |")

    kb = KnowledgeBase.load()
    cues = ["rooms_only", "objects_only", "clue"]
    print("\n| target | H | n | target_only SR % | " + " | ".join(f"{m} − target_only" for m in cues)
          + " |\n|---|---|---|---|" + "---|" * len(cues))
    for target in sorted({r["target"] for r in rows}, key=kb.entropy):
        sr = {m: bounded_mean([r["success"] for r in rows if r["method"] == m and r["target"] == target])
              for m in ["target_only", *cues]}
        n = sum(r["method"] == "clue" and r["target"] == target for r in rows)
        print(f"| {target} | {kb.entropy(target):.3f} | {n} | {100 * sr['target_only']:.1f} | "
              + " | ".join(f"{100 * (sr[m] - sr['target_only']):+.1f}" for m in cues) + " |")


if __name__ == "__main__":
    main()
