"""An episode's Meshcat recording as one self-contained HTML file (the replay of the
robot and CLUE's maps, §III-§IV, that a user opens in any browser, offline).

Drake's ``Meshcat.StaticHtml`` inlines Meshcat's JavaScript and every scene command as
``data:`` URLs; :func:`external_resources` checks that nothing the page loads comes
from the network, so the file still works without one.

Meshcat draws no text, so the page gets a caption of its own (:func:`caption_html`): a
fixed panel with the episode's title, its metrics, the legend of the markers and the
value maps' colour bar, in plain HTML and CSS.

Beside Meshcat's top-down scene, :class:`CameraFrames` adds the egocentric view that
VLFM's and Habitat's users get: per tick the camera's RGB image with the detector's
boxes and the depth perception used, side by side, shrunk to ``CAMERA_VIEW_SIZE`` and
JPEG-encoded (OpenCV) into the page (:func:`camera_panel_html`). The panel follows
Meshcat's animation clock (its recording's time is the simulated time) and has a tick
slider of its own.
"""

from __future__ import annotations

import base64
import html as html_text
import json
import re
from pathlib import Path

import cv2
import matplotlib
import numpy as np
from pydrake.geometry import Meshcat

from clue_drake.util.io import atomic_write_text

# What a page fetches by itself: src attributes (HTML or set from script), <link href>,
# CSS url(...), ES imports and fetch() calls. Other URLs in the inlined script (XML
# namespaces, help links such as the VR button's <a href>, WebXR profiles used only in
# VR mode) are never loaded on opening the page.
_URL = r"""((?:https?:)?//[^\s"'<>)]+)"""
_FETCHED = [re.compile(pattern + _URL, re.IGNORECASE) for pattern in (
    r"""\bsrc\s*=\s*["']?""",
    r"""<link\b[^>]*?\bhref\s*=\s*["']?""",
    r"""\burl\(\s*["']?""",
    r"""\bimport\s*\(?\s*["']""",
    r"""\bfetch\(\s*["']""",
)]


def external_resources(html: str) -> list[str]:
    """The network URLs that ``html`` would load when opened (empty when it is
    self-contained)."""
    return sorted({url for pattern in _FETCHED for url in pattern.findall(html)})


def metrics_line(result: dict) -> str:
    """One line of an episode's metrics (a row of ``run_episode``)."""
    return (f"{result['end_reason']} \u00b7 success {result['success']:.0f} \u00b7 "
            f"SPL {result['spl']:.3f} \u00b7 {result['steps']} steps \u00b7 "
            f"{result['path_length']:.1f} m driven \u00b7 DTG {result['distance_to_goal']:.2f} m")


def episode_title(result: dict) -> str:
    """"method -> target (category) · house · seed" of an episode's row."""
    house = (f"house file {Path(result['house_file']).name}" if result.get("house_file")
             else f"house seed {result['house_seed']}")
    target = result["target"]
    if result.get("target_category", target) != target:
        target = f"{target} ({result['target_category']})"
    return f"{result['method']} \u2192 {target} \u00b7 {house} \u00b7 seed {result['seed']}"


def _css_rgb(rgb) -> str:
    return "rgb(" + ", ".join(str(int(round(255 * float(c)))) for c in rgb[:3]) + ")"


def caption_html(title: str, lines: list[str], legend: dict[str, list[float]],
                 colormap: str, value_range: tuple, value_label: str) -> str:
    """A fixed panel over the page: ``title``, ``lines`` (metrics), ``legend`` (name ->
    sRGB in [0, 1]) and a colour bar of ``colormap`` over ``value_range``."""
    cmap = matplotlib.colormaps[colormap]
    stops = ", ".join(_css_rgb(cmap(i / 8)) for i in range(9))
    esc = html_text.escape
    swatches = "".join(
        f'<div><span style="display:inline-block;width:10px;height:10px;margin-right:5px;'
        f'background:{_css_rgb(rgb)}"></span>{esc(name)}</div>' for name, rgb in legend.items())
    return (
        '<div id="clue-caption" style="position:fixed;top:8px;left:8px;z-index:10;'
        'background:rgba(255,255,255,0.88);padding:8px 10px;border-radius:4px;'
        'font:12px sans-serif;color:#111;max-width:340px">'
        f'<div style="font-weight:bold;font-size:14px">{esc(title)}</div>'
        + "".join(f"<div>{esc(line)}</div>" for line in lines)
        + f'<div style="margin-top:6px">{swatches}</div>'
        f'<div style="margin-top:6px">{esc(value_label)}</div>'
        f'<div style="height:10px;background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between"><span>{esc(str(value_range[0]))}'
        f'</span><span>{esc(str(value_range[1]))}</span></div></div>')


CAMERA_VIEW_SIZE = (192, 144)
"""(px) width and height of each of the two images per tick: 83 ticks take ~1 MB."""
JPEG_QUALITY = 70
DEPTH_RANGE = (0.0, 5.0)
"""(m) depth colour scale of the camera panel and the video: the camera's useful range."""


def port_value(port, root_context):
    """``port`` evaluated in its system's context within ``root_context``."""
    return port.Eval(port.get_system().GetMyContextFromRoot(root_context))


class CameraFrames:
    """Collects one small RGB + depth frame per tick of ``clue`` (a built ClueDiagram)
    for the recording's camera panel. Pass :meth:`on_tick` to ``simulate``; the RGB
    image is rendered for it (the simulated perception never renders colour), the
    depth and detections are perception's own outputs."""

    def __init__(self, clue):
        self._rgb = clue.jackal.color_image
        self._depth = clue.perception.GetOutputPort("depth_image")
        self._detections = clue.perception.GetOutputPort("detections")
        self.times: list[float] = []
        self.jpegs: list[bytes] = []

    def on_tick(self, k: int, root_context) -> None:
        rgb = np.asarray(port_value(self._rgb, root_context).data)[..., :3]
        depth = np.asarray(port_value(self._depth, root_context).data)[..., 0]
        self.add(root_context.get_time(), rgb, depth, port_value(self._detections, root_context))

    def add(self, time: float, rgb: np.ndarray, depth: np.ndarray, detections) -> None:
        """One frame: ``rgb`` (H, W, 3) uint8 with ``detections``' boxes (pixels of
        ``rgb``) and labels, beside ``depth`` (H, W) metres (no return: black)."""
        w, h = CAMERA_VIEW_SIZE
        sx, sy = w / rgb.shape[1], h / rgb.shape[0]
        view = cv2.resize(np.ascontiguousarray(rgb), (w, h), interpolation=cv2.INTER_AREA)
        for d in detections:
            x0, y0, x1, y1 = (int(round(v)) for v in (d.box[0] * sx, d.box[1] * sy,
                                                       d.box[2] * sx, d.box[3] * sy))
            cv2.rectangle(view, (x0, y0), (x1, y1), (255, 59, 48), 1)
            cv2.putText(view, f"{d.category} {d.confidence:.2f}", (x0 + 1, max(y0 - 2, 8)),
                        cv2.FONT_HERSHEY_PLAIN, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
        valid = np.isfinite(depth) & (depth > 0)
        scaled = np.clip((np.where(valid, depth, 0) - DEPTH_RANGE[0]) / (DEPTH_RANGE[1] - DEPTH_RANGE[0]), 0, 1)
        coloured = cv2.applyColorMap((255 * scaled).astype(np.uint8), cv2.COLORMAP_MAGMA)  # BGR
        coloured[~valid] = 0
        coloured = cv2.resize(coloured, (w, h), interpolation=cv2.INTER_NEAREST)
        both = np.hstack([cv2.cvtColor(view, cv2.COLOR_RGB2BGR), coloured])
        ok, data = cv2.imencode(".jpg", both, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            raise RuntimeError("CameraFrames: OpenCV could not encode a JPEG frame")
        self.times.append(float(time))
        self.jpegs.append(data.tobytes())


def camera_panel_html(frames: CameraFrames) -> str:
    """A fixed panel (bottom left) showing ``frames``: the frame of the time Meshcat's
    animation shows, or of the tick its own slider picks (empty without frames)."""
    if not frames.jpegs:
        return ""
    urls = ["data:image/jpeg;base64," + base64.b64encode(j).decode("ascii") for j in frames.jpegs]
    w, h = CAMERA_VIEW_SIZE
    n = len(urls)
    return (
        '<div id="clue-camera" style="position:fixed;bottom:8px;left:8px;z-index:10;'
        'background:rgba(255,255,255,0.88);padding:6px 8px;border-radius:4px;font:12px sans-serif;color:#111">'
        f'<div>camera RGB with detections · depth 0–{DEPTH_RANGE[1]:g} m (black: no return)</div>'
        f'<img id="clue-camera-image" width="{2 * w}" height="{h}" alt="camera view">'
        f'<div><input id="clue-camera-tick" type="range" min="0" max="{n - 1}" value="0" style="width:{2 * w - 90}px">'
        f' <span id="clue-camera-label">tick 1 of {n}</span></div></div>'
        "<script>(function(){"
        f"const frames={json.dumps(urls)};const times={json.dumps([round(t, 3) for t in frames.times])};"
        "const image=document.getElementById('clue-camera-image');"
        "const slider=document.getElementById('clue-camera-tick');"
        "const label=document.getElementById('clue-camera-label');"
        "function show(i){i=Math.max(0,Math.min(frames.length-1,i));image.src=frames[i];slider.value=i;"
        "label.textContent='tick '+(i+1)+' of '+frames.length;}"
        "slider.addEventListener('input',()=>show(Number(slider.value)));show(0);"
        "let last=-1;setInterval(()=>{const a=window.viewer&&window.viewer.animator;"
        "if(!a||a.time===last)return;last=a.time;let i=0;"
        "while(i+1<times.length&&times[i+1]<=a.time+1e-6)i++;show(i);},100);"
        "})();</script>")


def save_recording_html(meshcat: Meshcat, path, caption: str = "") -> Path:
    """Publishes ``meshcat``'s recording (so the page replays it) and writes the
    visualizer's self-contained HTML snapshot to ``path`` atomically, with ``caption``
    (HTML: :func:`caption_html`, :func:`camera_panel_html`) at the top of its body.
    Raises RuntimeError if the page would fetch anything from the network."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"{path}: a recording is written as HTML; the name must end in .html")
    meshcat.PublishRecording()
    html = meshcat.StaticHtml()
    if caption:
        head, sep, rest = html.partition("<body>")
        if not sep:
            raise RuntimeError(f"{path}: Meshcat's static HTML has no <body> to caption")
        html = head + sep + caption + rest
    external = external_resources(html)
    if external:
        raise RuntimeError(f"{path}: Meshcat's static HTML would load {external}; "
                           f"it would not replay offline")
    atomic_write_text(path, html)
    return path
