"""``clue-drake bench tick``: what one closed-loop tick costs with each render engine,
beside the VTK depth + label render alone, measured in the same run.

The main job's episode (``diagrams/clue.yaml`` or ``--scenario``) runs for ``--ticks``
ticks once per engine per round, the engines taking turns for ``--rounds`` rounds so
that load from elsewhere on the machine falls on both alike; then both engines render
depth + label at ``--frames`` open poses of the same house (``bench render``'s
:func:`~clue_drake.bench.render.render_times`). Reported: the median tick per engine
(the median over rounds of each round's median tick), the last round's per-stage time
per tick (``render`` is the perception system's image pull), and the ratio the goal of
issue 23 is about: the GL tick over the VTK depth + label render. The engines' images
differ on a few pixels, which in time sends the runs down different paths, and then
their ticks cost differently for reasons other than the render: ``same_trajectory``
says whether the runs compared drove the same path (the main job's do for its first
45 ticks, hence the default ``--ticks``).

``--ticks 0`` runs whole episodes (to the agent's stop or the scenario's budget).
``tick_over_own_render`` is the goal of issue 15: each engine's mean tick over the mean
render of the same run (the ``render`` stage: the camera's depth + label render alone,
its depth noise is ``depth_noise``), both totals over that run's ticks.
"""

from __future__ import annotations

import statistics

import numpy as np

from clue_drake.commands.episode import DEFAULT_SCENARIO
from clue_drake.util.args import int_at_least


def add_arguments(parser) -> None:
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO),
                        help="scenario YAML (default: the main job's, diagrams/clue.yaml)")
    parser.add_argument("--scenario-text", default="", metavar="YAML",
                        help="YAML over the scenario, e.g. \"{house: {seed: 0, size: hm3d}}\" for the main job "
                             "in an HM3D-size house")
    parser.add_argument("--ticks", type=int_at_least(0), default=40,
                        help="ticks per episode run (0: whole episodes, to the agent's stop)")
    parser.add_argument("--rounds", type=int_at_least(1), default=2, help="runs per engine, in turns")
    parser.add_argument("--frames", type=int_at_least(1), default=20, help="timed render frames per engine")


def run(args) -> dict:
    # Imported here so `clue-drake --help` does not build the Drake scene modules.
    from clue_drake.bench.render import render_times
    from clue_drake.sim.diagram import build_clue_diagram, scenario_house
    from clue_drake.sim.episode import simulate
    from clue_drake.sim.scenario import load_scenario
    from clue_drake.world.scene import gl_unavailable

    scenario = load_scenario(args.scenario, text=args.scenario_text)
    scenario.max_steps = args.ticks or scenario.max_steps
    house = scenario_house(scenario)
    why = gl_unavailable()
    engines = ("vtk",) if why else ("gl", "vtk")
    medians = {e: [] for e in engines}
    over_render = {e: [] for e in engines}
    stages, ticks, paths = {}, {}, {}
    for _ in range(args.rounds):
        for engine in engines:
            scenario.camera.render_engine = engine
            clue = build_clue_diagram(scenario, house=house)
            out = simulate(clue)
            medians[engine].append(out["stage_ms"].pop("tick_total"))
            over_render[engine].append(out["wall_time_s"] * 1e3 / max(out["steps"], 1)
                                       / out["stage_ms"]["render"])
            stages[engine] = {k: round(v, 2) for k, v in out["stage_ms"].items()}
            ticks[engine] = out["steps"]
            paths[engine] = out["trajectory"]
    render = render_times(house, frames=args.frames, seed=scenario.house.seed,
                          params=scenario.camera, engines=engines)["engines"]
    figures = {
        "scenario": scenario.name, "house_seed": scenario.house.seed, "house_size": scenario.house.size,
        "target": scenario.target, "ticks_run": ticks, "rounds": args.rounds,
        "same_trajectory": all(p.shape == paths["vtk"].shape
                               and np.allclose(p, paths["vtk"], atol=1e-6) for p in paths.values()),
        "tick_median_ms": {e: round(statistics.median(m), 2) for e, m in medians.items()},
        "stage_ms_per_tick": stages,
        "tick_over_own_render": {e: round(statistics.median(r), 2) for e, r in over_render.items()},
        "render_depth_label_median_ms": {e: render[e]["depth_label_median_ms"] for e in engines},
    }
    figures["goal_tick_within_1_5_own_render"] = {
        e: r <= 1.5 for e, r in figures["tick_over_own_render"].items()}
    vtk_render = figures["render_depth_label_median_ms"]["vtk"]
    figures["vtk_tick_over_vtk_render"] = round(figures["tick_median_ms"]["vtk"] / vtk_render, 2)
    if why:
        figures["gl"] = {"unavailable": why}
    else:
        gl_tick = figures["tick_median_ms"]["gl"]
        figures["gl_tick_over_vtk_render"] = round(gl_tick / vtk_render, 2)
        figures["goal_gl_tick_within_vtk_render"] = gl_tick <= vtk_render
        figures["tick_speedup_gl_over_vtk"] = round(figures["tick_median_ms"]["vtk"] / gl_tick, 2)
    return figures
