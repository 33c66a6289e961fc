"""One closed-loop episode: build the diagram, simulate tick by tick, score it.

The episode ends on the agent's own stop (the navigation verifier's stop flag), on the
step budget, or on a failure (the robot stuck for good); ``end_reason`` says which,
from the evaluator's point of view:

- ``success``: STOP within the success distance of a goal view point;
- ``false_positive``: the agent accepted a target and stopped, but not at the goal;
- ``no_frontier``: nothing left to explore; ``stuck``: recovery gave up;
- ``timeout``: the step budget ran out.

``target_seen_steps`` counts the ticks at which an instance of the target was in the
camera's view by the house's ground truth (:func:`target_sightings`); a failure that is
not a false positive although the target was in view is a missed target
(``missed_target``), VLFM's and ApexNav's category.

Habitat counts every agent-initiated stop as STOP, so success is judged by distance
whatever the agent's reason; only the budget ending is not a STOP.
"""

import math
import time

import numpy as np
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import EventStatus
from shapely.geometry import Point, Polygon

from clue_drake.core.entropy import normalized_entropy
from clue_drake.core.verification import NavMode
from clue_drake.eval.episodes import EpisodeSpec
from clue_drake.eval.metrics import episode_metrics
from clue_drake.sim.diagram import ClueDiagram, build_clue_diagram
from clue_drake.sim.scenario import Scenario, load_scenario, preset_scenario
from clue_drake.world.counterfactual import furnishing_source
from clue_drake.world.house import house_file_sha256

# An instance counts as in view when it would span this many pixels both ways: the
# simulated detector's floor is 20 pixels of area, so 20 x 20 is an object it can find.
SIGHTING_MIN_PIXELS = 20


def target_sightings(clue: ClueDiagram, trajectory: np.ndarray) -> np.ndarray:
    """bool per logged pose (one per tick): an instance of the target in the camera's
    view there (:meth:`GroundTruth.in_camera_view` with the scenario's camera)."""
    cam = clue.scenario.camera
    hfov = math.radians(cam.hfov_deg)
    focal = cam.width / 2 / math.tan(hfov / 2)
    vfov = 2 * math.atan(cam.height / 2 / focal)
    return clue.ground_truth.in_camera_view(
        trajectory[:, :3], clue.target_category, hfov=hfov, vfov=vfov,
        depth_range=tuple(cam.depth_range), focal=focal, min_pixels=SIGHTING_MIN_PIXELS)


def _median_ms(samples) -> float:
    return float(np.median(samples) * 1e3) if len(samples) else 0.0


def simulate(clue: ClueDiagram, *, progress: bool = False, realtime_rate: float = 0.0,
             on_tick=None) -> dict:
    """Runs ``clue`` until the agent stops or the budget is spent; returns the raw
    outcome (no metrics). ``on_tick(k, context)`` is called at the end of every tick;
    ``realtime_rate`` > 0 paces the simulation (to watch it in Meshcat).

    One ``AdvanceTo``: the navigation verifier ends the simulation at the end of the
    tick it stopped in (it stops itself at the step budget; the horizon two ticks
    later only guards against one that never does), the pose logger holds the
    trajectory, and a simulator monitor sees each tick end (progress, wall time)."""
    scenario, schedule = clue.scenario, clue.scenario.schedule
    simulator = Simulator(clue.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=scenario.max_steps, desc=f"{scenario.method}: {clue.target_category}",
                   unit="tick", leave=False)
    tick_ends = []  # wall clock once initialised, then at each tick's end
    verifier, base = clue.exploration.navigation_verifier, clue.base
    # The cost of VERIFY: its ticks, and the metres the base drove on their commands
    # (a tick's command moves the base at the next tick).
    verify = {"ticks": 0, "metres": 0.0, "odometry": 0.0, "was_verifying": False}
    adapter = clue.mapping.knowledge_adaptation
    # [tick, contextual room, H, sightings] whenever the adapted room or H (2 decimals) changes.
    knowledge_log = []

    def monitor(root_context):
        k = len(tick_ends)
        if root_context.get_time() >= schedule.end_of_tick(k):
            tick_ends.append(time.perf_counter())
            odometry = float(base.GetOutputPort("odometry").Eval(base.GetMyContextFromRoot(root_context))[0])
            if verify["was_verifying"]:
                verify["metres"] += odometry - verify["odometry"]
            verify["odometry"] = odometry
            mode = verifier.GetOutputPort("mode").Eval(verifier.GetMyContextFromRoot(root_context))
            verify["was_verifying"] = mode == NavMode.VERIFY
            verify["ticks"] += verify["was_verifying"]
            if adapter is not None:
                _log_knowledge(knowledge_log, k, adapter, root_context)
            if bar is not None:
                bar.update()
            if on_tick is not None:
                on_tick(k, root_context)
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    tick_ends.append(time.perf_counter())
    status = simulator.AdvanceTo(schedule.end_of_tick(scenario.max_steps + 2))
    if bar is not None:
        bar.close()
    stopped = status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
    steps = schedule.tick_at(context.get_time())
    reason = (verifier.GetOutputPort("stop_reason").Eval(verifier.GetMyContextFromRoot(context))
              if stopped else "") or "budget"
    tick_wall = np.diff(tick_ends)
    stage_ms = clue.timer.per_tick_ms(steps)
    stage_ms["tick_total"] = _median_ms(tick_wall)
    bctx = base.GetMyContextFromRoot(context)
    return {
        "stop_reason": reason,
        "steps": min(steps, scenario.max_steps),
        "trajectory": clue.pose_logger.FindLog(context).data().T.copy(),
        "final_pose": base.GetOutputPort("robot_state").Eval(bctx).copy(),
        "path_length": float(base.GetOutputPort("odometry").Eval(bctx)[0]),
        "contacts": int(base.GetOutputPort("contact_count").Eval(bctx)[0]),
        "verify_ticks": verify["ticks"],
        "verify_metres": verify["metres"],
        "navigator": verifier.GetOutputPort("navigator").Eval(verifier.GetMyContextFromRoot(context)),
        "stage_ms": stage_ms,
        "wall_time_s": float(np.sum(tick_wall)),
        "knowledge_log": knowledge_log,
    }


def _log_knowledge(log: list, tick: int, adapter, root_context) -> None:
    adapter_context = adapter.GetMyContextFromRoot(root_context)
    k = adapter.GetOutputPort("knowledge").Eval(adapter_context)
    entry = [tick, k.contextual_room, round(normalized_entropy(k.p_room_vector()), 2),
             len(adapter.GetOutputPort("sightings").Eval(adapter_context))]
    if not log or log[-1][1:3] != entry[1:3]:
        log.append(entry)


def run_episode(scenario: Scenario, *, meshcat=None, record_path=None, progress: bool = False,
                realtime_rate: float = 0.0, house=None, ground_truth=None,
                knowledge_base=None, video_path=None) -> dict:
    """Builds and runs one episode; returns its metrics and diagnostics as a dict
    (what ``clue-drake episode run --json`` prints). ``video_path`` (.mp4 or .gif):
    also a video of it, one frame per tick (viz/video.py)."""
    t0 = time.perf_counter()
    clue = build_clue_diagram(scenario, house=house, ground_truth=ground_truth,
                              knowledge_base=knowledge_base, meshcat=meshcat)
    build_s = time.perf_counter() - t0
    camera = None
    if record_path is not None:
        if meshcat is None:
            raise ValueError("run_episode: record_path needs a meshcat to record into")
        from clue_drake.viz.recording import CameraFrames

        # Through the visualizer: it also keyframes the maps into Meshcat's one recording.
        clue.visualizer.StartRecording()
        camera = CameraFrames(clue)
    video = None
    if video_path is not None:
        from clue_drake.viz.video import EpisodeVideo

        video = EpisodeVideo(video_path, clue)
    per_tick = [f.on_tick for f in (video, camera) if f is not None]

    def on_tick(k, context):
        for f in per_tick:
            f(k, context)
    try:
        out = simulate(clue, progress=progress, realtime_rate=realtime_rate,
                       on_tick=on_tick if per_tick else None)
    except BaseException:
        if video:
            video.abort()
        raise
    result = score_episode(clue, out)
    result["build_s"] = round(build_s, 3)
    if record_path is not None:
        from clue_drake.viz.recording import camera_panel_html, episode_title, metrics_line, save_recording_html

        clue.visualizer.StopRecording()
        save_recording_html(meshcat, record_path, caption=clue.visualizer.caption(
            episode_title(result), [metrics_line(result)]) + camera_panel_html(camera))
    if video:
        video.finish(result)
    return result


def score_episode(clue: ClueDiagram, out: dict) -> dict:
    """Habitat metrics and diagnostics of a finished :func:`simulate` run."""
    scenario = clue.scenario
    gt, category = clue.ground_truth, clue.target_category
    start_distance = gt.distance_to_goal(clue.start[:2], category)
    final_xy = out["final_pose"][:2]
    final_distance = gt.distance_to_goal(final_xy, category)
    called_stop = out["stop_reason"] != "budget"
    metrics = episode_metrics(called_stop=called_stop, start_distance=start_distance,
                              final_distance=final_distance, path_length=out["path_length"],
                              steps=out["steps"], success_distance=scenario.success_distance)
    if metrics.success:
        end_reason = "success"
    elif out["stop_reason"] == "success":
        end_reason = "false_positive"
    elif out["stop_reason"] == "budget":
        end_reason = "timeout"
    else:
        end_reason = out["stop_reason"]
    seen = target_sightings(clue, out["trajectory"])
    k = clue.knowledge
    adapted = {"adapted_knowledge": out["knowledge_log"]} if out["knowledge_log"] else {}
    return {
        "method": scenario.method,
        "target": scenario.target,
        "target_category": category,
        "target_estimated": bool(k.estimated_from),
        "entropy": normalized_entropy(k.p_room_vector()),
        "house_seed": scenario.house.seed if not scenario.house.file else None,
        "house_file": scenario.house.file,
        "house_file_sha256": house_file_sha256(scenario.house.file) if scenario.house.file else None,
        "house_size": clue.house.size,
        "collision": scenario.base.collision,
        "actions": scenario.base.actions,
        "furnishing_source": clue.house.furnishing_source,
        "small_objects": scenario.house.small_objects if not scenario.house.file else None,
        "render_engine": clue.jackal.render_engine,
        "noise_scale": scenario.perception.noise_scale,
        "odometry_drift": scenario.perception.odometry.enabled,
        "seed": scenario.seed,
        "start": [float(v) for v in clue.start],
        "final_pose": [float(v) for v in out["final_pose"]],
        **metrics.as_dict(),
        "agent_stop_reason": out["stop_reason"],
        "end_reason": end_reason,
        "contacts": out["contacts"],
        "target_seen_steps": int(seen.sum()),
        "target_first_seen_step": int(np.argmax(seen)) if seen.any() else None,
        "missed_target": bool(seen.any()) and end_reason not in ("success", "false_positive"),
        **verification_cost(out, clue.house, category),
        "stage_ms": {n: round(v, 3) for n, v in out["stage_ms"].items()},
        "wall_time_s": round(out["wall_time_s"], 3),
        **adapted,
    }


def verification_cost(out: dict, house, category: str, radius: float = 1.0) -> dict:
    """What verification cost and how well it judged, for the result row: ticks and
    metres in VERIFY, views taken ("view_on_the_way": those taken where the way to a
    viewpoint passed another; "view_another_range": views taken at another range for
    want of another bearing, every view of that stage), decisions by kind ("single_view": an agreeing
    lone view deferred for want of a second viewpoint, so also counted in "defer"), and how
    many accept/reject decisions were right by the house's ground truth (a candidate
    within ``radius`` of an instance of the target category is real; the 1.0 m of
    Habitat's goal view points). Evaluation only: the agent never reads it."""
    nav = out["navigator"]
    instances = [Polygon(o.footprint()) for o in house.objects_of(category)]
    kinds = ("accept", "reject", "defer", "single_view", "view_on_the_way", "view_another_range")
    counts = dict.fromkeys(kinds, 0)
    right = 0
    for _, kind, position in nav.events:
        if kind not in counts:
            continue
        counts[kind] += 1
        if kind in ("accept", "reject"):
            real = any(p.distance(Point(position)) <= radius for p in instances)
            right += real == (kind == "accept")
    return {"verify_ticks": out["verify_ticks"], "verify_metres": round(out["verify_metres"], 3),
            "verify_views": nav.views_taken, **{f"verify_{k}": v for k, v in counts.items()},
            "verify_right": right}


def check_episode_collision(episodes, scenario: Scenario, source) -> None:
    """ValueError unless every episode's start was drawn for ``scenario``'s collision
    model: a disc start may be a cell the box cannot stand in, and a box set run with
    the disc would be recorded as a disc run."""
    wrong = [e.episode_id for e in episodes if e.collision != scenario.base.collision]
    if wrong:
        raise ValueError(f"{source}: {len(wrong)} episode(s) (first {wrong[0]!r}) have starts drawn for another "
                         f"collision model than the scenario's base.collision {scenario.base.collision!r}; "
                         f"generate the set with `episodes generate --collision {scenario.base.collision}`")


def episode_scenario(episode: EpisodeSpec, method: str, scenario_path: str | None = None) -> Scenario:
    """The scenario for one (episode, method) pair of a benchmark."""
    base = load_scenario(scenario_path, method=method) if scenario_path else preset_scenario(method)
    check_episode_collision([episode], base, f"episode {episode.episode_id}")
    base.house.seed, base.house.file = episode.house_seed or 0, episode.house_file
    base.house.size = episode.house_size
    base.house.counterfactual = episode.house_counterfactual
    base.target = episode.target
    base.start = list(episode.start)
    base.seed = episode.seed
    return base


def run_benchmark_pair(episode: EpisodeSpec, method: str, scenario_path: str | None = None) -> dict:
    """One benchmark row: the episode's metrics under ``method``; a crash is recorded as
    an ``error`` row instead of killing the whole run."""
    try:
        row = run_episode(episode_scenario(episode, method, scenario_path))
    except Exception as e:  # noqa: BLE001 - recorded, reported, never silently dropped
        return error_row(episode, method, f"{type(e).__name__}: {e}")
    row["episode_id"] = episode.episode_id
    return row


def error_row(episode: EpisodeSpec, method: str, error: str) -> dict:
    """The row of a pair that did not run to its end (``error`` says why): a failure
    until a rerun supersedes it (eval/benchmark.py)."""
    return {"method": method, "target": episode.target, "house_seed": episode.house_seed,
            "house_size": episode.house_size, "house_file": episode.house_file,
            **({} if episode.house_file else {"furnishing_source": furnishing_source(episode.house_counterfactual)}),
            "success": 0.0, "spl": 0.0, "soft_spl": 0.0,
            "distance_to_goal": episode.start_distance, "path_length": 0.0,
            "start_distance": episode.start_distance, "steps": 0,
            "end_reason": "error", "error": error, "episode_id": episode.episode_id}
