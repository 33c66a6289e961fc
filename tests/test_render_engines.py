"""Drake's two render engines, GL (the default) and VTK: their images agree, their
pixel-centre convention is the one intrinsics() assumes, GL falls back to VTK where it
cannot start, and the engine is a scenario field. The image checks render in a
subprocess (tests/render_engines_worker.py) under an X display, Xvfb where there is
none; ``bench tick`` runs here, as under scripts/test.sh (VTK on GLX beside GL)."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clue_drake.sim.scenario import load_scenario
from clue_drake.world.scene import RgbdCameraParams

ROOT = Path(__file__).resolve().parent.parent
PIXELS = 640 * 480


def _run(args, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def worker():
    """Three generated houses, eight open poses each, both engines in one process."""
    done = _run(["bash", "scripts/with-display.sh", sys.executable,
                 "tests/render_engines_worker.py", "0,1,2", "8"])
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.slow
def test_gl_and_vtk_images_agree_on_generated_houses(worker):
    assert worker["gl_unavailable"] == ""
    # VTK on GLX beside GL: its default EGL back-end and GL cannot share a process.
    assert worker["vtk_backend"] == "GLX"
    frames = worker["frames"]
    assert len(frames) == 24 and all(f["engines"] == ["vtk", "gl"] for f in frames)
    for f in frames:
        # Labels: identical but for silhouette-edge pixels the rasterisers split
        # differently (measured: at most 26 of 307200, 34 in all 24 frames).
        assert f["label_mismatch"] <= 1e-4 * PIXELS, f
        # Depth: the same pixels read "too near" and "no return"; elsewhere float32
        # round-off (median ~2e-7 m), those edge pixels, which see another surface
        # (> 1 cm: at most 45 pixels), and patches where two surfaces of one object
        # (or the ceiling) coincide and the engines break the depth tie differently
        # (> 1 mm: at most 274).
        assert f["depth_class_mismatch"] == 0, f
        assert f["depth_median_abs"] < 2e-6, f
        assert f["depth_over_1cm"] <= 2e-4 * PIXELS, f
        assert f["depth_over_1mm"] <= 2e-3 * PIXELS, f
        # Colour: the same lights in both, so within 1/255 on average (measured <= 0.19).
        assert f["rgb_mean_abs"] < 1.0, f
    assert sum(f["label_mismatch"] for f in frames) <= 1e-5 * PIXELS * len(frames)
    assert np.median([f["depth_p999_abs"] for f in frames]) < 1e-4


@pytest.mark.slow
def test_both_engines_draw_pixel_centres_as_intrinsics_says(worker):
    # A 0.5 m cube on the optical axis, face 2.25 m away: it covers the pixels whose
    # centres (integer coordinates) project inside its face, cx +- fx * 0.25 / 2.25.
    vtk, gl = worker["cubes"]
    assert (vtk["engine"], gl["engine"]) == ("vtk", "gl")
    for cube in (vtk, gl):
        fx, fy, cx, cy = cube["intrinsics"]
        assert (cx, cy) == (319.5, 239.5) and fx == fy == pytest.approx(388.191, abs=1e-3)
        half = fx * 0.25 / 2.25
        assert cube["cols"] == [math.ceil(cx - half), math.floor(cx + half)]  # 277, 362
        assert cube["rows"] == [math.ceil(cy - half), math.floor(cy + half)]
        assert cube["depth_centre"] == pytest.approx(2.25, abs=1e-5)
    # A renderer without the half pixel would have centred the cube on (320, 240).
    assert (sum(gl["cols"]) / 2, sum(gl["rows"]) / 2) == (319.5, 239.5)


def test_gl_falls_back_to_vtk_without_a_display():
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    code = ("from clue_drake.world.scene import render_engine_params, resolve_render_engine\n"
            "print(resolve_render_engine('gl'), resolve_render_engine('gl'),"
            " resolve_render_engine('vtk'), repr(render_engine_params('vtk').backend))\n")
    done = _run([sys.executable, "-c", code], env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["vtk", "vtk", "vtk", "''"]  # VTK on its default EGL
    notices = [line for line in done.stderr.splitlines() if "RenderEngineGl" in line]
    assert notices == ["clue-drake: RenderEngineGl cannot start (no X display: DISPLAY is "
                       "unset); rendering with RenderEngineVtk"]


def test_render_engine_is_a_scenario_field(tmp_path):
    assert RgbdCameraParams().render_engine == "gl"
    path = tmp_path / "s.yaml"
    path.write_text("method: clue\ncamera: {render_engine: vtk}\n")
    assert load_scenario(path).camera.render_engine == "vtk"
    path.write_text("method: clue\ncamera: {render_engine: ogre}\n")
    with pytest.raises(ValueError, match="render_engine must be one of"):
        load_scenario(path)


@pytest.mark.slow
def test_bench_tick_reports_both_engines_beside_the_vtk_render():
    from argparse import Namespace

    from clue_drake.bench import tick
    from clue_drake.world.scene import gl_unavailable

    fig = tick.run(Namespace(scenario=str(tick.DEFAULT_SCENARIO), scenario_text="{house: {seed: 1}}",
                             ticks=2, rounds=1, frames=1))
    assert (fig["house_seed"], fig["house_size"]) == (1, "small")  # the text over the file
    engines = ["vtk"] if gl_unavailable() else ["gl", "vtk"]  # GL under scripts/test.sh
    assert fig["ticks_run"] == {e: 2 for e in engines} and fig["same_trajectory"] is True
    assert list(fig["render_depth_label_median_ms"]) == engines
    for e in engines:
        assert fig["tick_median_ms"][e] > 0 and fig["stage_ms_per_tick"][e]["render"] > 0
        assert fig["stage_ms_per_tick"][e]["depth_noise"] > 0  # timed apart from the render
        assert fig["goal_tick_within_1_5_own_render"][e] == (fig["tick_over_own_render"][e] <= 1.5)
    vtk_render = fig["render_depth_label_median_ms"]["vtk"]
    assert fig["vtk_tick_over_vtk_render"] == pytest.approx(
        fig["tick_median_ms"]["vtk"] / vtk_render, abs=0.01)
    if "gl" in engines:
        assert fig["gl_tick_over_vtk_render"] == pytest.approx(
            fig["tick_median_ms"]["gl"] / vtk_render, abs=0.01)
        assert fig["goal_gl_tick_within_vtk_render"] == (fig["tick_median_ms"]["gl"] <= vtk_render)
