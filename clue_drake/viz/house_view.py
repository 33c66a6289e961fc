"""Look at a house in Meshcat: the scene of ``world/scene.py`` (floors, walls, furniture;
ceilings are perception-only so the view from above stays open)."""

from __future__ import annotations

import time

from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
    SceneGraph,
)
from pydrake.systems.framework import DiagramBuilder

from clue_drake.world.house import House
from clue_drake.world.scene import add_house


def look_at_house(meshcat: Meshcat, house: House) -> None:
    """Points Meshcat's camera down at the whole house from above its south side."""
    xmin, ymin, xmax, ymax = house.bounds
    cx, cy, size = (xmin + xmax) / 2, (ymin + ymax) / 2, max(xmax - xmin, ymax - ymin)
    meshcat.SetCameraPose(camera_in_world=[cx, cy - 0.7 * size, 1.1 * size],
                          target_in_world=[cx, cy, 0.0])


def show_house(house: House, *, seconds: float = 0.0, meshcat: Meshcat | None = None) -> str:
    """Draws ``house`` once in ``meshcat`` (a new one bound to localhost if None),
    prints and returns its URL, then keeps serving for ``seconds``."""
    if meshcat is None:
        meshcat = Meshcat(MeshcatParams(host="localhost"))
    builder = DiagramBuilder()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    add_house(scene_graph, house)
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                   MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    diagram.set_name("house_view")
    diagram.ForcedPublish(diagram.CreateDefaultContext())
    look_at_house(meshcat, house)
    url = meshcat.web_url()
    print(f"house in Meshcat: {url}")
    if seconds > 0:
        time.sleep(seconds)
    return url
