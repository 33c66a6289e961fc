"""``clue-drake episode run``: one closed-loop episode, its metrics as JSON."""

import argparse
import json
import sys
from pathlib import Path

from clue_drake.util.args import float_at_least, int_at_least, non_empty

# The shipped scenario; a checkout's, resolved from the package so any folder works.
DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "diagrams" / "clue.yaml"
# What a replay takes from its episode: setting any of them would not replay it.
_EPISODE_OWNS = ("scenario_text", "house", "house_seed", "target", "seed", "max_steps")


def register(sub):
    p = sub.add_parser("episode", help="run one closed-loop episode")
    esub = p.add_subparsers(dest="episode_command", metavar="ACTION", required=True)
    r = esub.add_parser(
        "run", help="simulate one episode and print its metrics",
        description="Builds the CLUE diagram of a scenario file, simulates it until the agent "
                    "stops or the step budget runs out, and prints Habitat ObjectNav metrics "
                    "(success, SPL, SoftSPL, DTG, path length, steps), the end reason and the "
                    "per-stage wall time per tick. Options override the scenario file. "
                    "--episode FILE:ID replays one benchmark episode exactly as `benchmark` "
                    "ran it (its house, target, start and seed; the same --scenario and "
                    "--method), e.g. with --record or --meshcat.",
        epilog="example: clue-drake episode run --episode out/episodes.json:h0000-0000-chair "
               "--method vlfm --record bed.html")
    r.add_argument("--scenario", default=None,
                   help=f"scenario YAML (see diagrams/; default {DEFAULT_SCENARIO.name} there; "
                        "with --episode, the method's preset, as `benchmark` without --scenario)")
    r.add_argument("--episode", metavar="FILE:ID",
                   help="replay episode ID of an episodes file (clue-drake episodes generate)")
    r.add_argument("--scenario-text", default="", metavar="YAML",
                   help="YAML that overrides the scenario file's keys, e.g. "
                        "\"{target: bed, max_steps: 100}\"; the options below override both")
    house = r.add_mutually_exclusive_group()
    house.add_argument("--house", help="house file (JSON/YAML) instead of the scenario's house")
    house.add_argument("--house-seed", type=int_at_least(0), help="generate the house from this seed")
    r.add_argument("--target", type=non_empty, help="target object, e.g. 'toilet' or an open-vocabulary name")
    r.add_argument("--accept-estimate", action="store_true",
                   help="run an open-vocabulary target even when its match is only an estimate "
                        "(low similarity, a known-distinct pair, a likely misspelling)")
    r.add_argument("--seed", type=int_at_least(0), help="seed of the start pose and of perception noise")
    r.add_argument("--method", help="method preset (clue, vlfm, apexnav, rooms_only, ...)")
    r.add_argument("--max-steps", type=int_at_least(1), help="step budget (default 500)")
    r.add_argument("--json", action="store_true", help="print the result as JSON only")
    r.add_argument("--meshcat", action="store_true",
                   help="show the episode live in Meshcat (localhost); prints the URL")
    r.add_argument("--realtime", type=float_at_least(0.0), default=None,
                   help="real-time rate (default 1.0 with --meshcat, else as fast as possible)")
    r.add_argument("--record", metavar="FILE.html",
                   help="save a self-contained HTML replay of the episode (implies Meshcat)")
    r.add_argument("--video", metavar="FILE.mp4|FILE.gif",
                   help="save a video: egocentric RGB with detections, depth and the top-down "
                        "value map, one frame per tick, the metrics on the last")
    r.add_argument("--wait", action="store_true",
                   help="with --meshcat: keep the Meshcat server up after the episode until "
                        "Ctrl-C (README.md, 'Meshcat from another machine': an SSH tunnel)")
    r.add_argument("--progress", action=argparse.BooleanOptionalAction, default=False,
                   help="show a bar counting ticks (default off)")
    r.set_defaults(func=run)


def _episode_scenario(args):
    """The scenario of a benchmark pair: ``--episode FILE:ID`` under ``--method``."""
    from clue_drake.eval.episodes import load_episodes
    from clue_drake.eval.provenance import scenario_provenance
    from clue_drake.sim.episode import episode_scenario

    clash = [f"--{n.replace('_', '-')}" for n in _EPISODE_OWNS if getattr(args, n) not in (None, "")]
    if clash:
        raise ValueError(f"--episode replays the episode's own settings; drop {', '.join(clash)}")
    file, sep, episode_id = args.episode.rpartition(":")
    if not sep or not file or not episode_id:
        raise ValueError(f"--episode: expected FILE:ID, got {args.episode!r}")
    episodes = {e.episode_id: e for e in load_episodes(file)}
    if episode_id not in episodes:
        raise ValueError(f"{file}: no episode {episode_id!r} (it holds {len(episodes)}, "
                         f"e.g. {next(iter(episodes))!r})")
    method = args.method or "clue"
    sha = scenario_provenance(method, args.scenario)["scenario_sha256"]
    # The row's provenance.scenario_sha256 says whether this is the benchmark's scenario.
    print(f"replaying {episode_id} under {method} (scenario sha256 {sha[:12]})", file=sys.stderr)
    return episode_scenario(episodes[episode_id], method, args.scenario)


def _overridden_scenario(args):
    """The scenario file (default :data:`DEFAULT_SCENARIO`) with the options over it."""
    from clue_drake.sim.scenario import load_scenario, revalidate

    path = args.scenario or DEFAULT_SCENARIO
    # --method replaces the file's preset; --scenario-text then applies over both.
    scenario = load_scenario(path, method=args.method, text=args.scenario_text)
    if args.house:
        scenario.house.file = args.house
    elif args.house_seed is not None:
        scenario.house.seed, scenario.house.file = args.house_seed, ""
    if args.target is not None:
        scenario.target = args.target
    if args.seed is not None:
        scenario.seed = args.seed
    if args.house or args.house_seed is not None or args.seed is not None:
        scenario.start = []  # another house or seed: draw the start from the seed
    if args.max_steps is not None:
        scenario.max_steps = args.max_steps
    return revalidate(scenario, path)


def run(args) -> int:
    from clue_drake.knowledge.loader import KnowledgeBase
    from clue_drake.sim.episode import run_episode

    if args.wait and not args.meshcat:
        raise ValueError("--wait keeps the live Meshcat up: it needs --meshcat")
    if args.video:
        from clue_drake.viz.video import check_video_path

        check_video_path(args.video)  # before the run, not after it
    if args.episode:
        scenario = _episode_scenario(args)
    else:
        scenario = _overridden_scenario(args)
    # The target resolves before anything starts; an estimate runs only when accepted.
    knowledge_base = KnowledgeBase.load(scenario.knowledge_file or None)
    knowledge_base.match(scenario.target, accept_estimate=args.accept_estimate)

    meshcat = None
    if args.meshcat or args.record:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    realtime = args.realtime if args.realtime is not None else (1.0 if args.meshcat else 0.0)
    result = run_episode(scenario, meshcat=meshcat, record_path=args.record,
                         progress=args.progress, realtime_rate=realtime,
                         knowledge_base=knowledge_base, video_path=args.video)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{result['method']} -> {result['target']}: {result['end_reason']} "
              f"(success {result['success']:.0f}, SPL {result['spl']:.3f}, "
              f"{result['steps']} steps, {result['path_length']:.1f} m driven, "
              f"DTG {result['distance_to_goal']:.2f} m)")
    for kind, path in (("recording", args.record), ("video", args.video)):
        if path:
            print(f"{kind}: {path}", file=sys.stderr)
    if args.wait:
        _wait_for_ctrl_c(meshcat)
    return 0


def _wait_for_ctrl_c(meshcat) -> None:
    import time

    print(f"Meshcat stays up at {meshcat.web_url()}; Ctrl-C ends", file=sys.stderr)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
