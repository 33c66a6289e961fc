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
from clue_drake.eval.metrics import bounded_mean
from clue_drake.eval.report import contact_summary, p_text, paired_comparisons, signed_interval, sr_spl_cells, summarize
from clue_drake.knowledge.loader import KnowledgeBase

ABLATIONS = ["target_only", "rooms_only", "objects_only", "fixed_05_05", "clue_apexnav_switch"]
PEERS = ["clue", "apexnav", "vlfm"]


def main() -> None:
    here = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    # As in the reports, a pair whose last row is an error counts as a failure.
    ablations = [r for r in read_results(here / "ablations") if r["method"] in ABLATIONS]
    peers = [r for r in read_results(here / "main") if r["method"] in PEERS]
    methods = ["clue", *ABLATIONS, "apexnav", "vlfm"]
    # The episodes every method ran, so each row, test and per-target cell covers the same ones.
    episodes = set.intersection(*({r["episode_id"] for r in ablations + peers if r["method"] == m}
                                  for m in methods))
    if not episodes:
        sys.exit(f"{here}: no episode that ablations/ and main/ ran under all of {', '.join(methods)}")
    rows = [r for r in ablations + peers if r["episode_id"] in episodes]
    summary = summarize(rows, methods)
    contacts = {c["method"]: c["per_episode"] for c in contact_summary(rows, methods)}
    comparisons = {c["method"]: c for c in paired_comparisons(rows, methods)}
    print(f"{len(episodes)} episodes\n\n| method | SR % (95% CI) | SPL % (95% CI) | clue − it: SR points "
          "(clue only / it only, McNemar p) | SPL points (95% CI) | contacts / episode |\n|---|---|---|---|---|---|")
    for m in methods:
        f = summary[m]
        paired = " | "
        if m in comparisons:
            c = comparisons[m]
            paired = (f"{100 * c['d_sr']:+.1f} ({c['only_reference']} / {c['only_method']}, "
                      f"{p_text(c['mcnemar_p'])}) | {signed_interval(c['d_spl'], c['d_spl_ci'])}")
        print(f"| {m} | {sr_spl_cells(f)} | {paired} | {contacts[m]:.2f} |")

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
