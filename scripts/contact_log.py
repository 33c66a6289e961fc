"""Where a method's contacts come from, tick by tick (docs/verification.md, "Contacts";
evaluation only, the agent never reads the house).

Runs METHOD on the first N episodes of each episodes file and, at each tick whose
contact count rose, classifies the contact: *first* (the follower was not already
recovering from one) or *recovery* (during the back-off or turn after a bump; before the
base's stop on contact, mostly the base still carrying its forward speed); the plan the
tick before drove (``""`` the normal one, else the planner's relaxation); the command
driven (``arc``, ``straight``, ``turn`` on the spot, ``reverse``); the robot's distance
to its own map's nearest OCCUPIED cell; the ground-truth clearance at its centre; and
whether the map holds the ground-truth obstacle cell nearest the robot (an OCCUPIED
cell within ``--near`` of it) or has it as floor. Prints one JSON line per contact and
per episode, then the totals.

    bash scripts/with-display.sh .venv/bin/python scripts/contact_log.py \\
        benchmarks/tuning_hm3d_60.json --count 12 --method clue
"""

import argparse
import json
from collections import Counter

import numpy as np
from room_placement_accuracy import count_episodes  # scripts/ is on the path when run as a file
from scipy import ndimage

from clue_drake.core.grid import OCCUPIED
from clue_drake.core.verification import NavMode
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import episode_scenario, score_episode, simulate


def command_kind(v: float, w: float) -> str:
    if v < 0:
        return "reverse"
    if v == 0:
        return "turn"
    return "straight" if abs(w) < 0.05 else "arc"


def episode_counts(episode, method: str, near: float) -> tuple[Counter, dict]:
    clue = build_clue_diagram(episode_scenario(episode, method))
    gt, base = clue.ground_truth, clue.base
    planner, follower = clue.exploration.frontier_planner, clue.exploration.path_follower
    verifier = clue.exploration.navigation_verifier
    projection = clue.mapping.depth_projection
    # The ground truth's nearest blocked cell to every cell, once.
    _, (near_row, near_col) = ndimage.distance_transform_edt(~(gt.obstacles | ~gt.footprint),
                                                             return_indices=True)
    counts, last = Counter(), {"contacts": 0, "relaxation": "", "command": (0.0, 0.0), "recovering": False,
                               "mode": NavMode.INIT_SPIN}

    def on_tick(k, root):
        base_context = base.GetMyContextFromRoot(root)
        contacts = int(base.GetOutputPort("contact_count").Eval(base_context)[0])
        follower_context = follower.GetMyContextFromRoot(root)
        if contacts > last["contacts"]:
            xy = base.GetOutputPort("robot_state").Eval(base_context)[:2]
            geo = projection.GetOutputPort("geometric_map").Eval(projection.GetMyContextFromRoot(root))
            to_occupied = ndimage.distance_transform_edt(geo.data != OCCUPIED) * geo.spec.resolution
            (r,), (c,) = geo.spec.world_to_cell(xy[None])
            (gr,), (gc,) = gt.spec.world_to_cell(xy[None])
            obstacle = gt.spec.cell_to_world(near_row[gr, gc], near_col[gr, gc])
            (mr,), (mc,) = geo.spec.world_to_cell(np.asarray(obstacle)[None])
            on_map = bool(geo.spec.contains(mr, mc))
            mapped = "obstacle" if on_map and to_occupied[mr, mc] <= near else (
                "floor" if on_map and geo.data[mr, mc] != 0 else "unseen")
            row = {"episode": episode.episode_id, "tick": k, "first": not last["recovering"],
                   "plan": last["relaxation"], "command": command_kind(*last["command"]),
                   "mode": last["mode"].name,
                   "to_map_obstacle_m": round(float(to_occupied[r, c]), 3),
                   "ground_truth_clearance_m": round(float(gt.clearance[gr, gc]), 3),
                   "nearest_obstacle_on_map_as": mapped}
            print(json.dumps(row), flush=True)
            counts[f"mode_{row['mode']}"] += 1
            if row["first"]:
                counts["first"] += 1
                counts[f"first_plan_{row['plan'] or 'normal'}"] += 1
                counts[f"first_command_{row['command']}"] += 1
                counts[f"first_mapped_as_{mapped}"] += 1
            else:
                counts["recovery"] += 1
        planner_state = planner.GetMyContextFromRoot(root).get_abstract_state(0).get_value()
        monitor = follower_context.get_abstract_state(0).get_value()
        mode = NavMode(verifier.GetOutputPort("mode").Eval(verifier.GetMyContextFromRoot(root)))
        last.update(contacts=contacts, relaxation=planner_state.relaxation, recovering=monitor.recovering, mode=mode,
                    command=tuple(float(x) for x in follower.GetOutputPort("command").Eval(follower_context)))

    row = score_episode(clue, simulate(clue, on_tick=on_tick))
    return counts, {"success": row["success"], "steps": row["steps"], "contacts": row["contacts"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", nargs="+", help="episodes JSON files")
    parser.add_argument("--count", type=int, default=12, help="first N episodes of each file")
    parser.add_argument("--method", default="clue", help="method preset")
    parser.add_argument("--near", type=float, default=0.1,
                        help="(m) the map holds an obstacle cell when an OCCUPIED cell lies this near it")
    args = parser.parse_args()
    total = count_episodes(args.episodes, args.count, episode_counts, args.method, args.near)
    print(json.dumps({"total": dict(sorted(total.items()))}))


if __name__ == "__main__":
    main()
