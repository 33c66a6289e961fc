"""What a method does once its target is in view, tick by tick (benchmarks/README.md,
"Where the SPL goes"; evaluation only, the agent never reads the house).

Runs METHOD on the first N episodes of each episodes file and prints per episode: the
step the target was first in the camera's view (the ground truth's), the first VERIFY
tick, the EXPLORE ticks between the two (the target in view but no candidate yet), and
the ticks in each navigator mode from the first sight on; then the totals of those
mode ticks.

    bash scripts/with-display.sh .venv/bin/python scripts/first_sight_log.py \\
        benchmarks/tuning_hm3d_60.json --count 20 --method clue
"""

import argparse
import json
from collections import Counter

from room_placement_accuracy import count_episodes  # scripts/ is on the path when run as a file

from clue_drake.core.verification import NavMode
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import episode_scenario, score_episode, simulate


def episode_counts(episode, method: str) -> tuple[Counter, dict]:
    clue = build_clue_diagram(episode_scenario(episode, method))
    verifier = clue.exploration.navigation_verifier
    modes = []

    def on_tick(k, root):
        modes.append(NavMode(verifier.GetOutputPort("mode").Eval(verifier.GetMyContextFromRoot(root))))

    row = score_episode(clue, simulate(clue, on_tick=on_tick))
    first_seen = row["target_first_seen_step"]
    first_verify = next((k for k, m in enumerate(modes) if m == NavMode.VERIFY), None)
    explore_before_verify = None
    if first_seen is not None and first_verify is not None and first_verify > first_seen:
        explore_before_verify = modes[first_seen:first_verify].count(NavMode.EXPLORE)
    after = Counter(f"after_sight_{m.name}" for m in modes[first_seen:]) if first_seen is not None else Counter()
    return after, {"success": row["success"], "spl": round(row["spl"], 3), "steps": row["steps"],
                   "end_reason": row["end_reason"], "first_seen": first_seen, "first_verify": first_verify,
                   "explore_in_view_before_verify": explore_before_verify}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", nargs="+", help="episodes JSON files")
    parser.add_argument("--count", type=int, default=12, help="first N episodes of each file")
    parser.add_argument("--method", default="clue", help="method preset")
    args = parser.parse_args()
    total = count_episodes(args.episodes, args.count, episode_counts, args.method)
    print(json.dumps({"total": dict(sorted(total.items()))}))


if __name__ == "__main__":
    main()
