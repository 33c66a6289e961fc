"""``clue-drake episodes generate``, ``clue-drake benchmark`` and ``clue-drake report``."""

import argparse
import json
import signal
import sys
from pathlib import Path

from clue_drake.util.args import int_at_least
from clue_drake.world.counterfactual import RULES as COUNTERFACTUAL_RULES
from clue_drake.world.house import HOUSE_SIZES


def _int_ranges(text: str) -> list[int]:
    """"0-19,25" -> [0, 1, ..., 19, 25]."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        try:
            lo, hi = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise ValueError(f"--houses: expected seeds like '0-19,25', got {text!r}") from None
        if not 0 <= lo <= hi:
            raise ValueError(f"--houses: {part!r} is not a range of seeds >= 0 (low-high, "
                             f"low <= high) in {text!r}")
        out.extend(range(lo, hi + 1))
    return out


def register(sub):
    e = sub.add_parser("episodes", help="make episode sets")
    esub = e.add_subparsers(dest="episodes_command", metavar="ACTION", required=True)
    g = esub.add_parser("generate", help="deterministic episodes from house seeds or files",
                        description="Episodes cycle through the HM3D targets each house holds; "
                                    "starts are drawn on each house's navigable grid from --seed.")
    g.add_argument("--houses", help="house seeds, e.g. 0-19 (default 0-19 without --house-files)")
    g.add_argument("--size", choices=HOUSE_SIZES, default="small", help="size preset of the seeds' houses")
    g.add_argument("--counterfactual", choices=COUNTERFACTUAL_RULES, default="",
                   help="the seeds' houses furnished against ProcTHOR's room statistics by this rule "
                        "(docs/houses.md, 'Counterfactual houses')")
    g.add_argument("--house-files", nargs="+", default=[], metavar="FILE",
                   help="house files (house generate, or your own) to draw episodes in too")
    g.add_argument("--per-house", type=int_at_least(1), default=6, help="episodes per house (default 6)")
    g.add_argument("--seed", type=int_at_least(0), default=0)
    g.add_argument("--collision", choices=("disc", "box"), default="disc",
                   help="draw starts for this base.collision (box: where the Jackal's chassis can turn)")
    g.add_argument("--shuffle", action="store_true",
                   help="list the episodes in a seeded random order, so a partial benchmark run "
                        "samples every house")
    g.add_argument("--out", required=True, help="episodes JSON file")
    g.set_defaults(func=_generate)

    b = sub.add_parser(
        "benchmark", help="run (episode, method) pairs in parallel, resumable",
        description="Runs every (episode, method) pair not yet in OUT/results.jsonl, in N "
                    "worker processes or on a Ray cluster, appending one JSON line per finished "
                    "pair; a killed run resumes where it stopped, and pairs that failed (error "
                    "rows) run again. Every row carries its provenance (scenario, code, packages, "
                    "machine); rows of another run are refused. Writes OUT/report.md at the end; "
                    "exits 1 when some pair failed, 2 on bad input (checked before the first "
                    "run), 130 on Ctrl-C and 143 on SIGTERM (rerun to resume). Prints the run's counts as JSON.",
        epilog="example: clue-drake benchmark --episodes out/episodes.json --methods clue,vlfm "
               "--workers 2 --out out/bench  ->  {\"pairs_total\": 240, \"pairs_run\": 240, ...}")
    b.add_argument("--episodes", required=True, help="episodes JSON (clue-drake episodes generate)")
    b.add_argument("--methods", default="clue,vlfm,apexnav",
                   help="comma-separated presets (default clue,vlfm,apexnav)")
    b.add_argument("--workers", type=int_at_least(1), default=1, help="local worker processes (default 1)")
    b.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster instead (e.g. auto)")
    b.add_argument("--scenario", help="scenario YAML whose parameters every pair uses")
    b.add_argument("--limit", type=int_at_least(1), help="only the first N episodes (a quick run)")
    b.add_argument("--out", required=True, help="results folder")
    b.add_argument("--record-failures", action="store_true",
                   help="run every pair that did not succeed once more into an HTML recording, "
                        "OUT/recordings/EPISODE-METHOD.html (clue-drake episode run --episode "
                        "replays any pair, too)")
    b.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show a bar counting finished (episode, method) pairs (default on)")
    b.set_defaults(func=_benchmark)

    r = sub.add_parser("report", help="write report.md and plots from a results folder")
    r.add_argument("out", help="results folder holding results.jsonl")
    r.add_argument("--title", default="clue-drake benchmark")
    r.add_argument("--reference", metavar="METHOD",
                   help="the method listed first and compared with every other "
                        "(default: clue where it ran, else the first by name)")
    r.set_defaults(func=_report)


def _generate(args) -> int:
    from clue_drake.eval.episodes import generate_episodes, save_episodes

    houses = args.houses if args.houses is not None or args.house_files else "0-19"
    episodes = generate_episodes(house_seeds=_int_ranges(houses) if houses else [],
                                 episodes_per_house=args.per_house, seed=args.seed,
                                 size=args.size, house_files=args.house_files,
                                 collision=args.collision, counterfactual=args.counterfactual,
                                 shuffle=args.shuffle)
    save_episodes(episodes, args.out)
    print(f"{len(episodes)} episodes -> {args.out}")
    return 0


def _benchmark(args) -> int:
    from clue_drake.eval.benchmark import BenchmarkInterrupted, run_benchmark, throughput_note
    from clue_drake.eval.episodes import load_episodes
    from clue_drake.eval.report import write_report
    from clue_drake.knowledge.loader import KnowledgeBase
    from clue_drake.sim.episode import check_episode_collision
    from clue_drake.sim.scenario import PRESETS, load_scenario, preset_scenario

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in PRESETS]
    if unknown or not methods:
        raise ValueError(f"--methods: unknown preset(s) {unknown}; known: {sorted(PRESETS)}")
    # Every input is checked before the first run: a bad one would fail every pair.
    episodes = load_episodes(args.episodes)[:args.limit]
    knowledge_file = None
    for m in methods:
        scenario = load_scenario(args.scenario, method=m) if args.scenario else preset_scenario(m)
        knowledge_file = scenario.knowledge_file or knowledge_file
        check_episode_collision(episodes, scenario, args.episodes)
    kb = KnowledgeBase.load(knowledge_file)
    for target in sorted({e.target for e in episodes}):
        kb.match(target)  # one the knowledge cannot resolve would fail every pair
    stopped_by = [signal.SIGINT]

    def on_sigterm(signum, frame):
        # `kill PID` (a run in the background, where Ctrl-C cannot reach it) stops the run
        # as Ctrl-C does: the pool's workers ended with it, the lock released, one line.
        stopped_by[0] = signum
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        summary = run_benchmark(episodes, methods, args.out, workers=args.workers,
                                scenario_path=args.scenario, ray_address=args.ray,
                                progress=args.progress,
                                record_failures=args.record_failures)
    except BenchmarkInterrupted as e:
        print(f"clue-drake: {e}", file=sys.stderr)
        return 128 + stopped_by[0]  # as a shell reports a command ended by the signal
    finally:
        signal.signal(signal.SIGTERM, previous)
    # This run's own figures; a run with nothing to do reports the last one on file.
    notes = throughput_note(summary) if summary["pairs_run"] else None
    summary["report"] = str(write_report(args.out, methods=methods, notes=notes))
    print(json.dumps(summary, indent=1))
    if summary["pairs_failed"]:
        print(f"clue-drake: error: {summary['pairs_failed']} of {summary['pairs_total']} pairs "
              f"failed (end_reason 'error' in {Path(args.out) / 'results.jsonl'}); run the same "
              "command again to rerun them", file=sys.stderr)
        return 1
    return 0


def _report(args) -> int:
    from clue_drake.eval.report import write_report

    print(write_report(args.out, title=args.title, reference=args.reference))
    return 0
