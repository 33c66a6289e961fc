"""Renders with both engines, GL and VTK, in one process and prints what
tests/test_render_engines.py checks, as JSON. Run as a script, under an X display
(scripts/with-display.sh), so GL stays out of pytest's own process.

Usage: python tests/render_engines_worker.py HOUSE_SEED[,HOUSE_SEED...] POSES_PER_HOUSE
"""

import json
import sys

import numpy as np
from pydrake.geometry import Box, GeometryInstance, PerceptionProperties, RenderLabel, Rgba, SceneGraph
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import RgbdSensor

from clue_drake.bench.render import sample_poses
from clue_drake.world.generator import generate_house
from clue_drake.world.scene import (
    R_BODY_OPTICAL,
    HouseRenderer,
    RgbdCameraParams,
    add_renderer,
    camera_config,
    gl_unavailable,
    intrinsics,
    render_engine_params,
)

ENGINES = ("vtk", "gl")
CUBE_LABEL = 7


def agreement(seeds, n_poses) -> list[dict]:
    """Per pose: how the GL frame differs from the VTK frame of the same pose."""
    rows = []
    for seed in seeds:
        house = generate_house(seed)
        renderers = {e: HouseRenderer(house, RgbdCameraParams(render_engine=e)) for e in ENGINES}
        for k, pose in enumerate(sample_poses(house, n_poses, seed)):
            vtk, gl = (renderers[e].render(*pose) for e in ENGINES)
            both = np.isfinite(vtk.depth) & np.isfinite(gl.depth) & (vtk.depth > 0) & (gl.depth > 0)
            diff = np.abs(vtk.depth[both].astype(float) - gl.depth[both])
            rows.append({
                "house_seed": seed, "pose": k,
                "engines": [renderers[e].render_engine for e in ENGINES],
                "label_mismatch": int((vtk.label != gl.label).sum()),
                # Pixels read "no return" (inf) or "too near" (0) by one engine only.
                "depth_class_mismatch": int(((vtk.depth == np.inf) != (gl.depth == np.inf)).sum()
                                            + ((vtk.depth == 0) != (gl.depth == 0)).sum()),
                "depth_median_abs": float(np.median(diff)),
                "depth_p999_abs": float(np.quantile(diff, 0.999)),
                "depth_max_abs": float(diff.max()),
                "depth_over_1mm": int((diff > 1e-3).sum()),
                "depth_over_1cm": int((diff > 1e-2).sum()),
                "rgb_mean_abs": float(np.abs(vtk.rgb.astype(int) - gl.rgb).mean()),
            })
    return rows


def cube_view(engine: str) -> dict:
    """A 0.5 m cube centred on the optical axis 2.5 m ahead: the rows and columns its
    label covers, its depth at the image centre, and the intrinsics reported."""
    params = RgbdCameraParams(render_engine=engine)
    builder = DiagramBuilder()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    used = add_renderer(scene_graph, params)
    source = scene_graph.RegisterSource("cube")
    cube = GeometryInstance(RigidTransform([2.5, 0.0, 0.88]), Box(0.5, 0.5, 0.5), "cube")
    props = PerceptionProperties()
    props.AddProperty("phong", "diffuse", Rgba(0.8, 0.3, 0.2, 1.0))
    props.AddProperty("label", "id", RenderLabel(CUBE_LABEL))
    cube.set_perception_properties(props)
    scene_graph.RegisterAnchoredGeometry(source, cube)
    color, depth = camera_config(params).MakeCameras()
    sensor = builder.AddNamedSystem("camera", RgbdSensor(
        scene_graph.world_frame_id(), RigidTransform(R_BODY_OPTICAL, [0.0, 0.0, 0.88]), color, depth))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    ctx = sensor.GetMyContextFromRoot(diagram.CreateDefaultContext())
    label = sensor.label_image_output_port().Eval(ctx).data[:, :, 0]
    z = sensor.depth_image_32F_output_port().Eval(ctx).data[:, :, 0]
    rows, cols = np.nonzero(label == CUBE_LABEL)
    k = intrinsics(params)
    return {"engine": used, "cols": [int(cols.min()), int(cols.max())],
            "rows": [int(rows.min()), int(rows.max())], "depth_centre": float(z[240, 320]),
            "intrinsics": [k.fx, k.fy, k.cx, k.cy]}


def main() -> None:
    seeds = [int(s) for s in sys.argv[1].split(",")]
    out = {"gl_unavailable": gl_unavailable(),
           "vtk_backend": render_engine_params("vtk").backend,
           "cubes": [cube_view(e) for e in ENGINES],
           "frames": agreement(seeds, int(sys.argv[2]))}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
