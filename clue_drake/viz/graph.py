"""The diagram graph of a CLUE system (the stages of the paper's Fig. 2 as Drake
systems and the connections between their ports), exported as Graphviz DOT, SVG or PNG,
or as a Mermaid flowchart that renders on GitHub and in Markdown previews.

DOT comes from Drake (``GetGraphvizString``, edges put in a stable order); SVG and PNG
from it through Graphviz's ``dot`` program; Mermaid is built directly from the Diagram's API (``GetSystems``,
``connection_map`` and the exported ports' locators), so it follows the same depth rule:
``max_depth`` 0 draws the whole diagram as one block, 1 its subsystems with nested
diagrams as blocks, None everything.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from pydrake.systems.framework import Diagram, System

from clue_drake.util.io import atomic_write_bytes, atomic_write_text

FORMATS = (".dot", ".gv", ".svg", ".png", ".mmd")
"""File name endings :func:`export_graph` writes."""


def graph_format(path) -> str:
    """The format ``path``'s ending names (one of FORMATS); raises ValueError otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: unknown graph format {suffix!r}; use one of {', '.join(FORMATS)}")
    return suffix


def _type_name(system: System) -> str:
    """The class name without namespace/module or template arguments
    ("drake::systems::Adder<double>" -> "Adder")."""
    name = re.sub(r"<.*>$", "", system.GetSystemType())
    return re.split(r"::|\.", name)[-1]


def _label(text: str) -> str:
    """Text safe inside a quoted Mermaid label (Mermaid's #code; entities)."""
    return (text.replace("#", "#35;").replace('"', "#quot;")
            .replace("<", "#lt;").replace(">", "#gt;"))


class _MermaidWriter:
    """Walks a diagram to a Mermaid flowchart: one node per drawn system, a subgraph
    per expanded diagram, one edge per connection between drawn ports."""

    def __init__(self, diagram: Diagram, max_depth: int | None):
        self._max_depth = max_depth
        self._ids: dict[str, str] = {}
        self._depth: dict[str, int] = {diagram.GetSystemPathname(): 0}
        self.lines = ["flowchart LR"]
        self.edges: list[str] = []
        if not self._expanded(diagram):
            self._node(diagram, "  ")
            return
        self._body(diagram, "  ")
        self._exported_ports(diagram)
        self.lines += self.edges

    def _id(self, system: System) -> str:
        return self._ids.setdefault(system.GetSystemPathname(), f"s{len(self._ids)}")

    def _expanded(self, system: System) -> bool:
        depth = self._depth[system.GetSystemPathname()]
        return isinstance(system, Diagram) and (self._max_depth is None or depth < self._max_depth)

    def _title(self, system: System) -> str:
        return f"{_label(system.get_name())}<br/><i>{_label(_type_name(system))}</i>"

    def _node(self, system: System, indent: str) -> None:
        self.lines.append(f'{indent}{self._id(system)}["{self._title(system)}"]')

    def _body(self, diagram: Diagram, indent: str) -> None:
        """Nodes and subgraphs of the diagram's subsystems, then its connections."""
        depth = self._depth[diagram.GetSystemPathname()]
        order = {}
        for i, system in enumerate(diagram.GetSystems()):
            order[system.GetSystemPathname()] = i
            self._depth[system.GetSystemPathname()] = depth + 1
            if self._expanded(system):
                # One line: Mermaid draws a two-line subgraph title over its first node.
                title = f"{_label(system.get_name())} ({_label(_type_name(system))})"
                self.lines.append(f'{indent}subgraph {self._id(system)}["{title}"]')
                self._body(system, indent + "  ")
                self.lines.append(f"{indent}end")
            else:
                self._node(system, indent)
        connections = sorted(diagram.connection_map().items(),
                             key=lambda kv: (order[kv[0][0].GetSystemPathname()], int(kv[0][1])))
        for (dst, dst_index), (src, src_index) in connections:
            source = self._producer(src, int(src_index))
            for sink in self._consumers(dst, int(dst_index)):
                self._edge(source, sink)

    def _producer(self, system: System, index: int) -> tuple[str, str]:
        """(node id, port name) that draws output ``index`` of ``system``."""
        while self._expanded(system):
            system, port_index = system.get_output_port_locator(system.get_output_port(index).get_index())
            index = int(port_index)
        return self._id(system), system.get_output_port(index).get_name()

    def _consumers(self, system: System, index: int) -> list[tuple[str, str]]:
        """(node id, port name) of every drawn input fed by input ``index`` of ``system``."""
        if not self._expanded(system):
            return [(self._id(system), system.get_input_port(index).get_name())]
        return [sink for inner, inner_index in
                system.GetInputPortLocators(system.get_input_port(index).get_index())
                for sink in self._consumers(inner, int(inner_index))]

    def _edge(self, source: tuple[str, str], sink: tuple[str, str]) -> None:
        label = _label(source[1] if source[1] == sink[1] else f"{source[1]} → {sink[1]}")
        self.edges.append(f'  {source[0]} -->|"{label}"| {sink[0]}')

    def _exported_ports(self, diagram: Diagram) -> None:
        """The top diagram's own input and output ports, as stadium-shaped nodes."""
        for i in range(diagram.num_input_ports()):
            port = diagram.get_input_port(i)
            node = f"in{i}"
            self.lines.append(f'  {node}(["{_label("input: " + port.get_name())}"])')
            for sink in self._consumers(diagram, i):
                self._edge((node, port.get_name()), sink)
        for i in range(diagram.num_output_ports()):
            port = diagram.get_output_port(i)
            node = f"out{i}"
            self.lines.append(f'  {node}(["{_label("output: " + port.get_name())}"])')
            self._edge(self._producer(diagram, i), (node, port.get_name()))


def mermaid_graph(diagram: Diagram, max_depth: int | None = None) -> str:
    """The diagram as a Mermaid flowchart (``flowchart LR``): nodes labelled with the
    system's name and class, a subgraph per nested diagram within ``max_depth``, and an
    edge per connection labelled "output → input" (one name where both are the same;
    exported ports resolved to the systems that own them)."""
    if max_depth is not None and max_depth < 0:
        raise ValueError(f"mermaid_graph: max_depth must be >= 0 or None, got {max_depth}")
    return "\n".join(_MermaidWriter(diagram, max_depth).lines) + "\n"


def _stable_dot(dot_source: str) -> str:
    """Drake's DOT with each run of edge lines sorted: Drake lists edges in the order of
    a map keyed by memory addresses, so the same diagram would give different files
    (and diffs) from run to run."""
    lines, out, run = dot_source.splitlines(), [], []
    for line in lines + [""]:
        if " -> " in line:
            run.append(line)
            continue
        out += sorted(run)
        run = []
        out.append(line)
    return "\n".join(out[:-1]) + ("\n" if dot_source.endswith("\n") else "")


def _dot_program() -> str:
    dot = shutil.which("dot")
    if dot is None:
        raise FileNotFoundError("rendering a graph to SVG or PNG needs Graphviz's `dot` program: "
                                "install the Debian package graphviz (apt-get install graphviz), "
                                "or export .dot / .mmd instead")
    return dot


def _render_dot(dot_source: str, fmt: str) -> bytes:
    result = subprocess.run([_dot_program(), f"-T{fmt}"], input=dot_source.encode(),
                            capture_output=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"dot -T{fmt} failed ({result.returncode}): "
                           f"{result.stderr.decode(errors='replace').strip()}")
    return result.stdout


def export_graph(diagram: Diagram, path, *, max_depth: int | None = None) -> Path:
    """Writes the diagram's graph to ``path`` in the format its ending names: ``.dot``
    / ``.gv`` (Graphviz source), ``.svg`` or ``.png`` (rendered by ``dot``), ``.mmd``
    (Mermaid). ``max_depth`` limits how deep nested diagrams are drawn (None: all)."""
    path = Path(path)
    suffix = graph_format(path)
    if max_depth is not None and max_depth < 0:
        raise ValueError(f"export_graph: max_depth must be >= 0 or None, got {max_depth}")
    if suffix == ".mmd":
        atomic_write_text(path, mermaid_graph(diagram, max_depth))
        return path
    dot_source = _stable_dot(diagram.GetGraphvizString(max_depth=max_depth))
    if suffix in (".dot", ".gv"):
        atomic_write_text(path, dot_source)
    elif suffix == ".svg":
        atomic_write_text(path, _render_dot(dot_source, "svg").decode())
    else:
        atomic_write_bytes(path, _render_dot(dot_source, "png"))
    return path
