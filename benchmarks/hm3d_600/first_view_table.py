"""SR, SPL and steps per method, split by when the target was first in the camera's view
(evaluation only: `target_first_seen_step` is the ground truth's, never the agent's): where
CLUE's SPL is lost against the peers (benchmarks/README.md, "Where the SPL goes").

    python benchmarks/hm3d_600/first_view_table.py FOLDER [REFERENCE]

FOLDER holds one benchmark's results.jsonl. The episodes are split by REFERENCE's
(default ``clue``) first sighting: during the initial spin (the first ``spin_steps``
steps, the same turn on the spot for every preset, so the same split for all), later,
or never; each method is then scored on the same episodes, with REFERENCE's paired SPL
difference against it. Error rows record no sighting, so their episodes are left out
(the other table scripts count an error as a failure instead).
"""

import statistics
import sys

from clue_drake.core.verification import NavigationParams
from clue_drake.eval.benchmark import is_error, read_results
from clue_drake.eval.metrics import bounded_mean, paired_difference
from clue_drake.eval.report import signed_interval


def first_view(row: dict, spin_steps: int) -> str:
    step = row["target_first_seen_step"]
    if step is None:
        return "never in view"
    return "in view during the spin" if step <= spin_steps else "first in view later"


def main(folder: str, reference: str = "clue") -> None:
    by_episode = {}
    for r in read_results(folder):
        if not is_error(r):
            by_episode.setdefault(r["episode_id"], {})[r["method"]] = r
    methods = sorted({m for runs in by_episode.values() for m in runs}, key=lambda m: (m != reference, m))
    if reference not in methods:
        raise SystemExit(f"{folder}: no rows of the reference method {reference!r} (methods: {', '.join(methods)})")
    shared = {e: runs for e, runs in by_episode.items() if set(runs) == set(methods)}
    spin_steps = NavigationParams().spin_steps
    print(f"{folder}: {len(shared)} episodes every method ran, split by {reference}'s first sight "
          f"of the target (the spin: steps 0-{spin_steps})")
    print("| first in view | episodes | method | SR % | SPL % | median steps | "
          f"SPL {reference} − method (95% CI) |")
    print("|---|---|---|---|---|---|---|")
    for bucket in ("in view during the spin", "first in view later", "never in view"):
        episodes = [e for e, runs in shared.items() if first_view(runs[reference], spin_steps) == bucket]
        for m in methods:
            rows = [shared[e][m] for e in episodes]
            if not rows:
                continue
            difference = ""
            if m != reference:
                d, lo, hi = paired_difference([shared[e][reference]["spl"] for e in episodes],
                                              [shared[e][m]["spl"] for e in episodes])
                difference = signed_interval(d, (lo, hi))
            print(f"| {bucket} | {len(rows)} | {m} | {100 * bounded_mean([r['success'] for r in rows]):.1f} "
                  f"| {100 * bounded_mean([r['spl'] for r in rows]):.1f} "
                  f"| {statistics.median(r['steps'] for r in rows):.0f} | {difference} |")


if __name__ == "__main__":
    if not 2 <= len(sys.argv) <= 3:
        raise SystemExit(__doc__)
    main(*sys.argv[1:])
