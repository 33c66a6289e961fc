"""``clue-drake bench render|stages|tick|perception|houses``: print measured figures, as a
table or (``--json``) as JSON."""

from __future__ import annotations

import importlib
import json

from clue_drake.util.text import figures_table

BENCHMARKS = {
    "render": "median render time per 640x480 frame in a generated house",
    "stages": "median time per tick of each mapping stage beside the render time",
    "tick": "closed-loop tick per render engine beside the VTK depth + label render",
    "perception": "per-frame time of each perception backend, simulated detector error rates",
    "houses": "generated houses at a size preset beside small: rooms, area, objects, episodes, render",
}


def register(sub):
    p = sub.add_parser("bench", help="micro-benchmarks that print their figures")
    bsub = p.add_subparsers(dest="bench", metavar="BENCH", required=True)
    for name, help_text in BENCHMARKS.items():
        bp = bsub.add_parser(name, help=help_text,
                             description=f"Measures the {help_text} and prints one line per "
                                         "figure (nested names joined with dots), or JSON "
                                         "with --json.",
                             epilog=f"example: clue-drake bench {name} --json > {name}.json")
        bp.add_argument("--json", action="store_true", help="print only the JSON figures")
        module = importlib.import_module(f"clue_drake.bench.{name}")
        module.add_arguments(bp)
        bp.set_defaults(func=_runner(module))


def _runner(module):
    def run(args):
        figures = module.run(args)
        if args.json:
            print(json.dumps(figures, indent=1))
        else:
            print(figures_table(figures))
        return 0

    return run
