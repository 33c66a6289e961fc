"""Where a method's last detection of its target came from, and whether another scenario's
run of the same episode ever detected anything there (docs/verification.md, "Standing
off obstacles with the band"; evaluation only, the agent never reads the house).

Runs METHOD on the named episodes with ``--scenario`` (and with ``--against``, the
presets' defaults when omitted) and prints per episode: the outcome, the last localised
detection of the target category at ``--min-confidence`` or more (the one a stop on
detection acts on; tick, confidence, robot distance) with the house object nearest it,
and the against run's detections of any confidence within 1 m of that place.

    bash scripts/with-display.sh .venv/bin/python scripts/false_stop_log.py \\
        benchmarks/tuning_hm3d_60.json --method vlfm --scenario S h1119-0019-bed ...
"""

import argparse
import json
import math

import numpy as np

from clue_drake.eval.episodes import load_episodes
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import episode_scenario, score_episode, simulate

NEAR = 1.0  # m: a detection this close to another is taken for the same place


def run_with_detections(episode, method: str, scenario: str | None):
    """The episode's result row and its target detections: (tick, confidence, [x, y],
    robot distance), in order."""
    clue = build_clue_diagram(episode_scenario(episode, method, scenario))
    perception, base, target = clue.perception, clue.base, clue.target_category
    detections = []

    def on_tick(k, root):
        pose = base.state_output.Eval(base.GetMyContextFromRoot(root))
        for d in perception.GetOutputPort("detections").Eval(perception.GetMyContextFromRoot(root)):
            if d.category == target and d.position_W is not None:
                xy = np.asarray(d.position_W)[:2]
                detections.append((k, round(d.confidence, 2), xy.round(2).tolist(),
                                   round(float(np.hypot(*(xy - pose[:2]))), 2)))
    return clue, score_episode(clue, simulate(clue, on_tick=on_tick)), detections


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", help="episodes JSON file")
    parser.add_argument("ids", nargs="+", help="episode ids")
    parser.add_argument("--method", default="vlfm", help="method preset")
    parser.add_argument("--scenario", help="scenario file of the run looked at")
    parser.add_argument("--against", help="scenario file of the run compared with (default: the preset as it is)")
    parser.add_argument("--min-confidence", type=float, default=0.4,
                        help="the detections looked at (default 0.4, the vlfm preset's detection_confidence)")
    args = parser.parse_args()
    by_id = {e.episode_id: e for e in load_episodes(args.episodes)}
    for episode_id in args.ids:
        clue, row, detections = run_with_detections(by_id[episode_id], args.method, args.scenario)
        line = {"episode": episode_id, "end_reason": row["end_reason"], "steps": row["steps"],
                "target_first_seen_step": row["target_first_seen_step"]}
        strong = [d for d in detections if d[1] >= args.min_confidence]
        if strong:
            tick, confidence, xy, distance = strong[-1]
            nearest = min(clue.house.objects, key=lambda o: math.dist(o.position[:2], xy))
            _, other, other_detections = run_with_detections(by_id[episode_id], args.method, args.against)
            line |= {"last_detection": {"tick": tick, "confidence": confidence, "xy": xy,
                                        "robot_distance": distance, "nearest_object": nearest.category,
                                        "object_distance": round(math.dist(nearest.position[:2], xy), 2)},
                     "against_end_reason": other["end_reason"],
                     "against_detections_there": [(k, c, r) for k, c, p, r in other_detections
                                                  if math.dist(p, xy) < NEAR]}
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
