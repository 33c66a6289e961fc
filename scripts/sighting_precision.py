"""How many of the online adaptation's object nodes are real objects, by how often and how
confidently they were detected (docs/knowledge.md, "False detections"; evaluation only,
the agent never reads the house).

Runs ``clue_adaptive`` on the first N episodes of each episodes file and, at the last
tick, takes each object node of a category the adapter reads (one with a knowledge
entry); a node is *real* when an object of its category stands within ``--radius`` of
it in the house. Counts real and false nodes for each threshold pair (detections merged
into the node >= VIEWS, best confidence >= CONFIDENCE), the rule of
:func:`~clue_drake.core.knowledge_adaptation.is_sighting`. Prints one JSON line per
episode and the totals.

    bash scripts/with-display.sh .venv/bin/python scripts/sighting_precision.py \\
        benchmarks/tuning_hm3d_12.json
"""

import argparse
from collections import Counter

import numpy as np
from room_placement_accuracy import count_episodes  # scripts/ is on the path when run as a file

from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import episode_scenario, score_episode, simulate

VIEWS = (1, 2, 3, 4)
CONFIDENCES = (0.0, 0.5, 0.6, 0.7)


def episode_counts(episode, radius: float) -> tuple[Counter, dict]:
    clue = build_clue_diagram(episode_scenario(episode, "clue_adaptive"))
    adapter = clue.mapping.knowledge_adaptation
    last = {}

    def on_tick(k, root):
        last["nodes"] = adapter.GetInputPort("object_nodes").Eval(adapter.GetMyContextFromRoot(root))

    row = score_episode(clue, simulate(clue, on_tick=on_tick))
    counts = Counter()
    for node in last.get("nodes", []):
        if node.category not in adapter.categories:
            continue
        xy = node.position_W[:2]
        real = any(np.hypot(*(np.asarray(o.position[:2]) - xy)) <= radius
                   for o in clue.house.objects_of(node.category))
        for views in VIEWS:
            for confidence in CONFIDENCES:
                if node.n_observations >= views and node.confidence >= confidence:
                    counts[f"{'real' if real else 'false'}_{views}_{confidence}"] += 1
    return counts, {"success": row["success"], "steps": row["steps"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", nargs="+", help="episodes JSON files")
    parser.add_argument("--count", type=int, default=12, help="first N episodes of each file")
    parser.add_argument("--radius", type=float, default=1.0, help="(m) a node this near an object of its class is real")
    args = parser.parse_args()
    total = count_episodes(args.episodes, args.count, episode_counts, args.radius)
    print("views  confidence  real  false  precision %")
    for views in VIEWS:
        for confidence in CONFIDENCES:
            real, false = total[f"real_{views}_{confidence}"], total[f"false_{views}_{confidence}"]
            print(f"{views:5d}  {confidence:10.1f}  {real:4d}  {false:5d}  {100 * real / max(real + false, 1):11.1f}")


if __name__ == "__main__":
    main()
