"""Top-1 frontier agreement between frontier-value rules on identical frames (docs/peers.md).

Runs the ``vlfm`` preset on the first N episodes of an episodes file (the step budget
capped) and, at every tick with two frontiers or more, scores the same frontiers on the
same v_sem by "max" (the old ``vlfm_first_detection`` rule), "median" (counting unseen
zeros) and "median_nonzero" (VLFM's ``pixel_value_within_radius``); prints, per episode
and in all, the share of ticks whose best frontier by median_nonzero is also a best one
by the other rule.

    scripts/with-display.sh .venv/bin/python scripts/peer_frontier_agreement.py \
        --episodes benchmarks/tuning_12.json --count 6 --max-steps 200
"""

import argparse
import json

import numpy as np

from clue_drake.core.exploration import frontier_scores
from clue_drake.eval.episodes import load_episodes
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import episode_scenario, simulate

RULES = ("max", "median")


def episode_agreement(episode, max_steps: int) -> dict:
    scenario = episode_scenario(episode, "vlfm")
    scenario.max_steps = max_steps
    clue = build_clue_diagram(scenario)
    projection, fusion = clue.mapping.depth_projection, clue.mapping.semantic_fusion
    counts = dict.fromkeys(("frames", *RULES), 0)

    def on_tick(_, root):
        frontiers = np.asarray(projection.GetOutputPort("frontiers").Eval(projection.GetMyContextFromRoot(root)))
        if len(frontiers) < 2:
            return
        v_sem = fusion.GetOutputPort("v_sem").Eval(fusion.GetMyContextFromRoot(root))
        best = int(np.argmax(frontier_scores(v_sem, frontiers, radius=0.5, reduction="median_nonzero")))
        counts["frames"] += 1
        for rule in RULES:
            other = frontier_scores(v_sem, frontiers, radius=0.5, reduction=rule)
            counts[rule] += bool(other[best] >= other.max() - 1e-12)  # a tie for best agrees

    simulate(clue, on_tick=on_tick)
    return {"episode": episode.episode_id, **counts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", required=True)
    parser.add_argument("--count", type=int, default=6)
    parser.add_argument("--max-steps", type=int, default=200)
    args = parser.parse_args()
    total = dict.fromkeys(("frames", *RULES), 0)
    for episode in load_episodes(args.episodes)[:args.count]:
        row = episode_agreement(episode, args.max_steps)
        print(json.dumps(row), flush=True)
        for key in total:
            total[key] += row[key]
    frames = max(total["frames"], 1)
    print(json.dumps({"frames": total["frames"], **{f"top1_agree_{r}": round(total[r] / frames, 3) for r in RULES}}))


if __name__ == "__main__":
    main()
