"""How often the online adaptation places a sighting in its true room type (docs/knowledge.md,
"Online adaptation"; evaluation only, the agent never reads the house).

Runs ``clue_adaptive`` on the first N episodes of each episodes file and, every K ticks,
reads each object node of a category the adapter reads (one with a knowledge entry) the way the
adapter does (:func:`room_scores`: each room channel's mean over the observed cells
within ``room_radius``) and places it by each rule below; a placement is right when it
names the room type of the house's room around the node (nodes outside every room are
left out). Rules: ``raw`` (the best channel), the channel mean minus the channel's mean
over all observed cells (``minus_mean``), divided by it (``ratio_mean``), the z-score
over observed cells (``zscore``), and the adapter's :func:`room_at` with each margin of
MARGINS (``raw`` abstaining when its best two channels are closer). Prints one JSON line per episode and the totals.

    bash scripts/with-display.sh .venv/bin/python scripts/room_placement_accuracy.py \\
        benchmarks/adaptation_16/tuning_counterfactual_12.json
"""

import argparse
import json
from collections import Counter

import numpy as np

from clue_drake.core.knowledge_adaptation import room_at, room_scores
from clue_drake.eval.episodes import load_episodes
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import episode_scenario, score_episode, simulate

MARGINS = (0.02, 0.03, 0.04, 0.06, 0.08)  # raw score units (scores live in [0, 0.5])


def readings(scores: np.ndarray, observed: np.ndarray) -> dict[str, np.ndarray]:
    """Each rule's per-room values for one node; ``observed``: every observed cell's room
    scores, (m, n rooms)."""
    mean, std = observed.mean(axis=0), observed.std(axis=0)
    return {"raw": scores, "minus_mean": scores - mean, "ratio_mean": scores / mean,
            "zscore": (scores - mean) / np.maximum(std, 1e-9)}


def episode_counts(episode, every: int) -> tuple[Counter, dict]:
    clue = build_clue_diagram(episode_scenario(episode, "clue_adaptive"))
    adapter = clue.mapping.knowledge_adaptation
    spec, channels, radius = adapter._spec, adapter._room_channels, adapter._params.room_radius
    rooms, relevant = list(channels), adapter.categories
    counts = Counter()

    def on_tick(k, root):
        if k % every:
            return
        ctx = adapter.GetMyContextFromRoot(root)
        data = adapter.GetInputPort("value_maps").Eval(ctx).data
        maps = data[..., list(channels.values())]
        observed = maps[maps.max(axis=2) > 0]
        for node in adapter.GetInputPort("object_nodes").Eval(ctx):
            if node.category not in relevant:
                continue
            room = clue.house.room_at(node.position_W[:2])
            scores = room_scores(node.position_W[:2], data, spec, channels, radius)
            if room is None or scores is None:
                continue
            counts["sightings"] += 1
            for rule, values in readings(scores, observed).items():
                counts[rule] += rooms[int(np.argmax(values))] == room.type
            for margin in MARGINS:
                placed = room_at(node.position_W[:2], data, spec, channels, radius, margin)
                if placed is not None:
                    counts[f"raw_placed_{margin}"] += 1
                    counts[f"raw_right_{margin}"] += placed == room.type

    row = score_episode(clue, simulate(clue, on_tick=on_tick))
    return counts, {"success": row["success"], "spl": round(row["spl"], 4), "end_reason": row["end_reason"]}


def count_episodes(paths, count: int, episode_counts, *args) -> Counter:
    """``episode_counts(episode, *args)`` over the first ``count`` episodes of each file
    in ``paths``, one JSON line printed per episode; the counts summed."""
    total = Counter()
    for path in paths:
        for episode in load_episodes(path)[:count]:
            counts, outcome = episode_counts(episode, *args)
            total += counts
            print(json.dumps({"episode": episode.episode_id, **outcome, **counts}), flush=True)
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", nargs="+", help="episodes JSON files")
    parser.add_argument("--count", type=int, default=12, help="first N episodes of each file")
    parser.add_argument("--every", type=int, default=10, help="read the nodes every K ticks")
    args = parser.parse_args()
    total = count_episodes(args.episodes, args.count, episode_counts, args.every)
    n = max(total["sightings"], 1)
    summary = {rule: round(100 * total[rule] / n, 1) for rule in ("raw", "minus_mean", "ratio_mean", "zscore")}
    for margin in MARGINS:
        placed = total[f"raw_placed_{margin}"]
        right = total[f"raw_right_{margin}"]
        summary[f"raw_margin_{margin}"] = {"placed_pct": round(100 * placed / n, 1),
                                           "right_pct_of_placed": round(100 * right / max(placed, 1), 1),
                                           "right_minus_wrong": 2 * right - placed}
    print(json.dumps({"sightings": total["sightings"], "raw_right_minus_wrong": 2 * total["raw"] - n,
                      "right_pct": summary}))


if __name__ == "__main__":
    main()
