"""``clue-drake episodes generate``, ``clue-drake benchmark`` and ``clue-drake report``."""

import json


def _int_ranges(text: str) -> list[int]:
    """"0-19,25" -> [0, 1, ..., 19, 25]."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        try:
            out.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
        except ValueError:
            raise ValueError(f"--houses: expected seeds like '0-19,25', got {text!r}") from None
    return out


def register(sub):
    e = sub.add_parser("episodes", help="make episode sets")
    esub = e.add_subparsers(dest="episodes_command", metavar="ACTION", required=True)
    g = esub.add_parser("generate", help="deterministic episodes from house seeds",
                        description="Episodes cycle through the six HM3D targets; starts are "
                                    "drawn on each house's navigable grid from --seed.")
    g.add_argument("--houses", default="0-19", help="house seeds, e.g. 0-19 (default)")
    g.add_argument("--per-house", type=int, default=6, help="episodes per house (default 6)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--out", required=True, help="episodes JSON file")
    g.set_defaults(func=_generate)

    b = sub.add_parser(
        "benchmark", help="run (episode, method) pairs in parallel, resumable",
        description="Runs every (episode, method) pair not yet in OUT/results.jsonl, in N "
                    "worker processes or on a Ray cluster, appending one JSON line per finished "
                    "pair; a killed run resumes where it stopped. Writes OUT/report.md at the end.")
    b.add_argument("--episodes", required=True, help="episodes JSON (clue-drake episodes generate)")
    b.add_argument("--methods", default="clue,vlfm,apexnav",
                   help="comma-separated presets (default clue,vlfm,apexnav)")
    b.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    b.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster instead (e.g. auto)")
    b.add_argument("--scenario", help="scenario YAML whose parameters every pair uses")
    b.add_argument("--limit", type=int, help="only the first N episodes (a quick run)")
    b.add_argument("--out", required=True, help="results folder")
    b.add_argument("--no-progress", action="store_true")
    b.set_defaults(func=_benchmark)

    r = sub.add_parser("report", help="write report.md and plots from a results folder")
    r.add_argument("out", help="results folder holding results.jsonl")
    r.add_argument("--title", default="clue-drake benchmark")
    r.set_defaults(func=_report)


def _generate(args) -> int:
    from clue_drake.eval.episodes import generate_episodes, save_episodes

    episodes = generate_episodes(house_seeds=_int_ranges(args.houses),
                                 episodes_per_house=args.per_house, seed=args.seed)
    save_episodes(episodes, args.out)
    print(f"{len(episodes)} episodes -> {args.out}")
    return 0


def _benchmark(args) -> int:
    from clue_drake.eval.benchmark import run_benchmark
    from clue_drake.eval.episodes import load_episodes
    from clue_drake.eval.report import write_report
    from clue_drake.sim.scenario import PRESETS

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in PRESETS]
    if unknown:
        raise ValueError(f"--methods: unknown preset(s) {unknown}; known: {sorted(PRESETS)}")
    episodes = load_episodes(args.episodes)[:args.limit]
    summary = run_benchmark(episodes, methods, args.out, workers=args.workers,
                            scenario_path=args.scenario, ray_address=args.ray,
                            progress=not args.no_progress)
    summary["report"] = str(write_report(args.out, methods=methods))
    print(json.dumps(summary, indent=1))
    return 0


def _report(args) -> int:
    from clue_drake.eval.report import write_report

    print(write_report(args.out, title=args.title))
    return 0
