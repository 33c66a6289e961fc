"""An episode's Meshcat recording as one self-contained HTML file (the replay of the
robot and CLUE's maps, §III-§IV, that a user opens in any browser, offline).

Drake's ``Meshcat.StaticHtml`` inlines Meshcat's JavaScript and every scene command as
``data:`` URLs; :func:`external_resources` checks that nothing the page loads comes
from the network, so the file still works without one.

Meshcat draws no text, so the page gets a caption of its own (:func:`caption_html`): a
fixed panel with the episode's title, its metrics, the legend of the markers and the
value maps' colour bar, in plain HTML and CSS.
"""

from __future__ import annotations

import html as html_text
import re
from pathlib import Path

import matplotlib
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


def save_recording_html(meshcat: Meshcat, path, caption: str = "") -> Path:
    """Publishes ``meshcat``'s recording (so the page replays it) and writes the
    visualizer's self-contained HTML snapshot to ``path`` atomically, with ``caption``
    (HTML, :func:`caption_html`) at the top of its body. Raises RuntimeError if the
    page would fetch anything from the network."""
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
