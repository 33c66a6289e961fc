"""The noise sweep on hm3d_600: clue and vlfm at perception noise scale 0 (``noise_0/``),
1 (``main/``) and 2 (``noise_2/``) on the episodes both methods have run at every scale,
with paired tests of clue against vlfm at each scale and of each method at 0 and 2
against itself at 1 (exact McNemar for SR, paired bootstrap for SPL): how the noise
figures of benchmarks/README.md ("hm3d_600", the noise sweep) were computed.

    python benchmarks/hm3d_600/noise_table.py [FOLDER]

FOLDER: a rerun's folder holding noise_0/, main/ and noise_2/ as here (default: this one).
"""

import sys
from pathlib import Path

from clue_drake.eval.benchmark import read_results
from clue_drake.eval.report import contact_summary, p_text, paired_comparisons, signed_interval, sr_spl_cells, summarize

METHODS = ["clue", "vlfm"]
SCALES = {0: "noise_0", 1: "main", 2: "noise_2"}


def main() -> None:
    here = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    # As in the reports, a pair whose last row is an error counts as a failure. Each row
    # is labelled with its scale ("clue@0") so the paired tests can pair across scales.
    rows = [dict(r, method=f"{r['method']}@{s}") for s, folder in SCALES.items()
            for r in read_results(here / folder) if r["method"] in METHODS]
    labels = [f"{m}@{s}" for s in SCALES for m in METHODS]
    episodes = set.intersection(*({r["episode_id"] for r in rows if r["method"] == label} for label in labels))
    if not episodes:
        sys.exit(f"{here}: no episode that {', '.join(SCALES.values())} ran under all of {', '.join(METHODS)}")
    rows = [r for r in rows if r["episode_id"] in episodes]
    summary = summarize(rows, labels)
    contacts = {c["method"]: c["per_episode"] for c in contact_summary(rows, labels)}
    print(f"{len(episodes)} episodes\n\n| noise scale | method | SR % (95% CI) | SPL % (95% CI) | "
          "false-positive stops | contacts / episode |\n|---|---|---|---|---|---|")
    for label in labels:
        f = summary[label]
        method, scale = label.split("@")
        print(f"| {scale} | {method} | {sr_spl_cells(f)} "
              f"| {sum(r['method'] == label and r['end_reason'] == 'false_positive' for r in rows)} "
              f"| {contacts[label]:.2f} |")
    print("\n| reference − other | SR points (reference only / other only, McNemar p) "
          "| SPL points (95% CI) |\n|---|---|---|")
    pairs = [[f"clue@{s}", f"vlfm@{s}"] for s in SCALES]
    pairs += [[f"{m}@1", f"{m}@{s}"] for m in METHODS for s in (0, 2)]
    for pair in pairs:
        for c in paired_comparisons(rows, pair):
            print(f"| {c['reference']} − {c['method']} | {100 * c['d_sr']:+.1f} ({c['only_reference']} / "
                  f"{c['only_method']}, {p_text(c['mcnemar_p'])}) | {signed_interval(c['d_spl'], c['d_spl_ci'])} |")


if __name__ == "__main__":
    main()
