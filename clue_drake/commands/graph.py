"""``clue-drake graph SCENARIO --out FILE``: export a scenario's closed-loop diagram
(the paper's Fig. 2 pipeline as Drake systems) as DOT, SVG, PNG or Mermaid, by the
output file's ending; ``--out`` may be repeated to write several formats from one build.
"""

from __future__ import annotations

from pathlib import Path

from clue_drake.util.args import int_at_least


def register(sub):
    p = sub.add_parser("graph", help="export a scenario's diagram graph (DOT, SVG, PNG or Mermaid)")
    p.add_argument("scenario", type=Path, help="scenario YAML file (e.g. diagrams/clue.yaml)")
    p.add_argument("--out", type=Path, action="append", required=True,
                   help="output file: .dot/.gv, .svg, .png (need Graphviz's dot) or .mmd "
                        "(Mermaid); repeat for several")
    p.add_argument("--depth", type=int_at_least(0), default=None,
                   help="how deep nested diagrams are drawn (0: one block; default: all)")
    p.set_defaults(func=_graph)


def _graph(args) -> int:
    # Lazily: building a diagram imports Drake and the whole pipeline.
    from clue_drake.sim.diagram import build_clue_diagram
    from clue_drake.sim.scenario import load_scenario
    from clue_drake.viz.graph import export_graph, graph_format

    for out in args.out:  # fail before the build, not after it
        graph_format(out)
    diagram = build_clue_diagram(load_scenario(args.scenario)).diagram
    for out in args.out:
        export_graph(diagram, out, max_depth=args.depth)
        print(f"wrote {out}")
    return 0
