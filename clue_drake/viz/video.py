"""An episode as a video (MP4 or GIF): what VLFM's and Habitat's users look at.

One frame per tick, three panels: the egocentric RGB image with the detector's boxes and
labels, the depth image, and the top-down view (the paper's Fig. 2) of the fused value
map v_sem over the geometric map's obstacles, with the robot, its trajectory, the planned
path and the goal. Maps are drawn only on the house's cells (the ground truth's
footprint), so nothing spreads beyond its walls, and on one fixed colour scale for the
whole episode (``viz.map_colors.VALUE_RANGE``), so colours compare across frames. A title names
the method, target, house and tick; the last frame adds the episode's metrics.

Frames are drawn with matplotlib (Agg) and streamed to imageio as they come (no frame
is kept): MP4 through imageio-ffmpeg (its own ffmpeg binary, from PyPI), GIF through
Pillow. The file is written under a temporary name and renamed when complete, so a
failed run leaves no video.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from clue_drake.core.grid import FREE, OCCUPIED, GridLayer
from clue_drake.viz.map_colors import VALUE_RANGE
from clue_drake.viz.recording import DEPTH_RANGE, episode_title, metrics_line, port_value

FORMATS = (".mp4", ".gif")
FRAME_SIZE = (1280, 480)
"""(px) width and height, multiples of 16 as H.264 encoders want."""


def check_video_path(path) -> Path:
    """``path`` as a Path; ValueError naming it unless it ends in .mp4 or .gif."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"{path}: a video is written as {' or '.join(FORMATS)}; "
                         "the name must end in one of them")
    return path


class EpisodeVideo:
    """Writes one frame per tick of ``clue`` (a built ClueDiagram) to ``path``. Pass
    :meth:`on_tick` to ``simulate``; :meth:`finish` adds the metrics frame and closes
    the file, :meth:`abort` drops it."""

    def __init__(self, path, clue, *, fps: float = 5.0):
        import imageio.v2 as imageio
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.path = check_video_path(path)
        self._tmp = self.path.with_name(f".{self.path.stem}.tmp{self.path.suffix}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._clue = clue
        self.frames = 0
        gt = clue.ground_truth
        self._extent = gt.spec.extent
        self._cells = np.stack(gt.spec.cell_centers(), axis=-1)  # (rows, cols, 2)
        self._house = gt.footprint.astype(bool)
        self._trail = [np.asarray(clue.start[:2], dtype=float)]
        mapping, exploration = clue.mapping, clue.exploration
        self._ports = {
            # The depth perception and the map used (noisy, held in state): no second render.
            "rgb": clue.jackal.color_image, "depth": clue.perception.GetOutputPort("depth_image"),
            "detections": clue.perception.GetOutputPort("detections"),
            "v_sem": mapping.semantic_fusion.GetOutputPort("v_sem"),
            "geometric_map": mapping.depth_projection.GetOutputPort("geometric_map"),
            "path": exploration.frontier_planner.GetOutputPort("path"),
            "pose": clue.base.GetOutputPort("robot_state"),
        }
        if self.path.suffix.lower() == ".gif":
            kwargs = {"duration": 1000.0 / fps, "loop": 0}  # Pillow: ms per frame
        else:
            kwargs = {"fps": fps, "macro_block_size": 16, "quality": 6}
        self._writer = imageio.get_writer(self._tmp, **kwargs)
        w, h = FRAME_SIZE
        self._plt = plt
        self._fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
        grid = self._fig.add_gridspec(1, 3, width_ratios=[1.0, 1.0, 1.25], left=0.02,
                                      right=0.93, top=0.86, bottom=0.10, wspace=0.18)
        self._axes = [self._fig.add_subplot(grid[0, i]) for i in range(3)]
        self._depth_bar = self._value_bar = None
        self._last = None  # the last tick's outputs, drawn again under the metrics

    def _title(self, extra: str) -> str:
        s = self._clue.scenario
        return episode_title({"method": s.method, "target": s.target, "seed": s.seed,
                              "target_category": self._clue.target_category,
                              "house_file": s.house.file, "house_seed": s.house.seed}
                             ) + f" \u00b7 {extra}"

    def on_tick(self, k: int, root_context) -> None:
        """Draws the frame of tick ``k`` from the diagram's outputs at ``root_context``."""
        values = {name: port_value(port, root_context) for name, port in self._ports.items()}
        self._trail.append(np.asarray(values["pose"][:2], dtype=float))
        self._draw(values, f"tick {k + 1} of {self._clue.scenario.max_steps}")

    def _draw(self, v: dict, header: str, footer: str = "") -> None:
        rgb_ax, depth_ax, map_ax = self._axes
        for ax in self._axes:
            ax.clear()
            ax.set_xticks([])
            ax.set_yticks([])
        rgb = np.asarray(v["rgb"].data)[..., :3]
        rgb_ax.imshow(rgb)
        rgb_ax.set_title("camera RGB, detections", fontsize=10)
        for d in v["detections"]:
            x0, y0, x1, y1 = d.box
            rgb_ax.add_patch(self._plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False,
                                                 edgecolor="#ff3b30", linewidth=1.5))
            rgb_ax.text(x0, max(y0 - 3, 8), f"{d.category} {d.confidence:.2f}", color="white",
                        fontsize=7, bbox={"facecolor": "#ff3b30", "pad": 1, "linewidth": 0})
        depth = np.asarray(v["depth"].data)[..., 0]
        shown = depth_ax.imshow(np.where(np.isfinite(depth), depth, np.nan), cmap="magma",
                                vmin=DEPTH_RANGE[0], vmax=DEPTH_RANGE[1])
        depth_ax.set_title("depth", fontsize=10)
        if self._depth_bar is None:
            self._depth_bar = self._fig.colorbar(shown, ax=depth_ax, fraction=0.046, pad=0.02)
            self._depth_bar.set_label("m", fontsize=8)
        self._draw_map(map_ax, v)
        self._fig.suptitle(self._title(header), fontsize=11)
        if footer:
            self._fig.text(0.5, 0.02, footer, ha="center", fontsize=11, weight="bold")
        self._fig.canvas.draw()
        frame = np.asarray(self._fig.canvas.buffer_rgba())[..., :3]
        self._writer.append_data(frame)
        self.frames += 1
        for text in list(self._fig.texts):
            text.remove()

    def _on_house(self, layer: GridLayer) -> np.ndarray:
        """``layer`` resampled onto the ground truth's grid (nearest cell); NaN outside
        the house and outside the layer."""
        out = layer.value_at(self._cells.reshape(-1, 2)).reshape(self._house.shape)
        out[~self._house] = np.nan
        return out

    def _draw_map(self, ax, v: dict) -> None:
        ax.imshow(np.where(self._house, 0.92, np.nan), cmap="gray", vmin=0, vmax=1,
                  origin="lower", extent=self._extent)
        sem = self._on_house(v["v_sem"])
        geometric = self._on_house(v["geometric_map"])
        sem[~np.isin(geometric, (FREE, OCCUPIED))] = np.nan  # only what the camera has seen
        shown = ax.imshow(sem, cmap="viridis", vmin=VALUE_RANGE[0], vmax=VALUE_RANGE[1],
                          origin="lower", extent=self._extent)
        occupied = geometric == OCCUPIED
        ax.imshow(np.where(occupied, 1.0, np.nan), cmap="gray_r", vmin=0, vmax=1.2,
                  origin="lower", extent=self._extent)
        trail = np.array(self._trail)
        ax.plot(trail[:, 0], trail[:, 1], color="#ff9500", linewidth=1.5, label="trajectory")
        path = np.asarray(getattr(v["path"], "waypoints", np.zeros((0, 2))), dtype=float)
        if len(path):
            ax.plot(path[:, 0], path[:, 1], "--", color="#ff2d55", linewidth=1.4, label="planned path")
            ax.plot(path[-1, 0], path[-1, 1], "*", color="#ff2d55", markersize=11, label="goal")
        x, y, yaw = (float(c) for c in v["pose"][:3])
        ax.plot(x, y, "o", color="#007aff", markersize=7, label="robot")
        ax.arrow(x, y, 0.5 * np.cos(yaw), 0.5 * np.sin(yaw), color="#007aff", width=0.04)
        ax.set_xlim(self._extent[:2])
        ax.set_ylim(self._extent[2:])
        ax.set_aspect("equal")
        ax.set_title("top-down: v_sem over obstacles (house cells only)", fontsize=10)
        # Below the map, so it never hides what it explains.
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=4, fontsize=7,
                  frameon=False)
        if self._value_bar is None:
            self._value_bar = self._fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
            self._value_bar.set_label("v_sem (fixed scale)", fontsize=8)
        self._last = v

    def finish(self, result: dict) -> Path:
        """Adds a last frame with ``result``'s metrics, closes and publishes the file."""
        if self.frames:
            self._draw(self._last, "end of episode", metrics_line(result))
        self._close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self._close()
        self._tmp.unlink(missing_ok=True)

    def _close(self) -> None:
        self._writer.close()
        self._plt.close(self._fig)
