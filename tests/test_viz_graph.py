"""Diagram graph export (clue_drake/viz/graph.py) and `clue-drake graph`."""

import shutil
from pathlib import Path

import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, PassThrough

from clue_drake.cli import main
from clue_drake.viz import graph
from clue_drake.viz.graph import export_graph, mermaid_graph

HAS_DOT = shutil.which("dot") is not None
SCENARIO = str(Path(__file__).resolve().parents[1] / "diagrams" / "clue.yaml")


def _diagram():
    """source -> adder.u0; source -> inner(pass) -> adder.u1; an exported input feeding
    the inner diagram's second pass-through and an exported output."""
    inner = DiagramBuilder()
    first = inner.AddNamedSystem("first_pass", PassThrough(2))
    second = inner.AddNamedSystem("second_pass", PassThrough(2))
    inner.ExportInput(first.get_input_port(), "u")
    inner.ExportInput(second.get_input_port(), "aux")
    inner.ExportOutput(first.get_output_port(), "y")
    inner_diagram = inner.Build()
    inner_diagram.set_name("inner")

    builder = DiagramBuilder()
    source = builder.AddNamedSystem("source", ConstantVectorSource([1.0, 2.0]))
    adder = builder.AddNamedSystem("adder", Adder(2, 2))
    builder.AddSystem(inner_diagram)
    builder.Connect(source.get_output_port(), adder.get_input_port(0))
    builder.Connect(source.get_output_port(), inner_diagram.get_input_port(0))
    builder.Connect(inner_diagram.get_output_port(0), adder.get_input_port(1))
    builder.ExportInput(inner_diagram.get_input_port(1), "extra")
    builder.ExportOutput(adder.get_output_port(), "sum")
    diagram = builder.Build()
    diagram.set_name("top")
    return diagram


def test_mermaid_has_every_system_and_connection():
    text = mermaid_graph(_diagram())
    assert text.splitlines() == [
        "flowchart LR",
        '  s0["source<br/><i>ConstantVectorSource</i>"]',
        '  s1["adder<br/><i>Adder</i>"]',
        '  subgraph s2["inner (Diagram)"]',
        '    s3["first_pass<br/><i>PassThrough</i>"]',
        '    s4["second_pass<br/><i>PassThrough</i>"]',
        "  end",
        '  in0(["input: extra"])',
        '  out0(["output: sum"])',
        '  s0 -->|"y0 → u0"| s1',
        '  s3 -->|"y → u1"| s1',  # inner's exported output resolved to first_pass
        '  s0 -->|"y0 → u"| s3',  # ... and its exported input
        '  in0 -->|"extra → u"| s4',
        '  s1 -->|"sum"| out0',  # same name on both ends: said once
    ]


def test_mermaid_depth_one_draws_nested_diagrams_as_blocks():
    lines = mermaid_graph(_diagram(), max_depth=1).splitlines()
    assert '  s2["inner<br/><i>Diagram</i>"]' in lines
    assert not any("first_pass" in line for line in lines)
    assert '  s2 -->|"y → u1"| s1' in lines and '  in0 -->|"extra → aux"| s2' in lines
    assert mermaid_graph(_diagram(), max_depth=0).splitlines() == [
        "flowchart LR", '  s0["top<br/><i>Diagram</i>"]']


def test_mermaid_labels_are_escaped():
    builder = DiagramBuilder()
    builder.AddNamedSystem('a "quoted" <name> #1', PassThrough(1))
    text = mermaid_graph(builder.Build())
    assert 'a #quot;quoted#quot; #lt;name#gt; #35;1<br/>' in text


def test_dot_names_the_systems(tmp_path):
    out = export_graph(_diagram(), tmp_path / "g.dot")
    text = out.read_text()
    assert text.startswith("digraph")
    for name in ("name=top", "name=source", "name=adder", "name=inner", "name=first_pass"):
        assert name in text
    shallow = export_graph(_diagram(), tmp_path / "g1.gv", max_depth=1).read_text()
    assert "name=inner" in shallow and "name=first_pass" not in shallow


def test_dot_edges_come_in_a_stable_order():
    # Drake orders edges by memory address; each run of edge lines is sorted.
    dot = "digraph {\ns9:y0:e -> s2:u0:w\ns10:y0:e -> s2:u1:w\nsubgraph {\nb -> c\na -> c\n}\n}\n"
    assert graph._stable_dot(dot) == ("digraph {\ns10:y0:e -> s2:u1:w\ns9:y0:e -> s2:u0:w\n"
                                      "subgraph {\na -> c\nb -> c\n}\n}\n")


@pytest.mark.skipif(not HAS_DOT, reason="Graphviz's dot is not installed")
def test_svg_and_png_are_rendered_by_dot(tmp_path):
    svg = export_graph(_diagram(), tmp_path / "g.svg").read_text()
    assert "<svg" in svg and "first_pass" in svg
    png = export_graph(_diagram(), tmp_path / "g.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 1000


def test_missing_dot_and_unknown_formats_fail_clearly(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="g.txt.*unknown graph format '.txt'"):
        export_graph(_diagram(), tmp_path / "g.txt")
    monkeypatch.setattr(graph.shutil, "which", lambda name: None)
    with pytest.raises(FileNotFoundError, match="Debian package graphviz"):
        export_graph(_diagram(), tmp_path / "g.svg")
    assert not (tmp_path / "g.svg").exists()
    export_graph(_diagram(), tmp_path / "g.mmd")  # Mermaid and DOT need no dot program


def test_cli_exports_the_shipped_scenario(tmp_path, capsys):
    mmd, dot = tmp_path / "clue.mmd", tmp_path / "clue.dot"
    assert main(["graph", SCENARIO, "--out", str(mmd), "--out", str(dot)]) == 0
    text = mmd.read_text()
    for name in ("scene_graph", "jackal_camera", "diff_drive_base", "perception", "depth_projection",
                 "value_map_integrator", "object_cue_layer", "semantic_fusion", "frontier_planner",
                 "navigation_verifier", "path_follower"):
        assert f'["{name}<br/>' in text
    assert '-->|"v_sem"|' in text and "name=semantic_fusion" in dot.read_text()
    assert main(["graph", SCENARIO, "--out", str(tmp_path / "x.txt")]) == 2
    assert "unknown graph format" in capsys.readouterr().err
