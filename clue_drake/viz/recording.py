"""An episode's Meshcat recording as one self-contained HTML file (the replay of the
robot and CLUE's maps, §III-§IV, that a user opens in any browser, offline).

Drake's ``Meshcat.StaticHtml`` inlines Meshcat's JavaScript and every scene command as
``data:`` URLs; :func:`external_resources` checks that nothing the page loads comes
from the network, so the file still works without one.
"""

from __future__ import annotations

import re
from pathlib import Path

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


def save_recording_html(meshcat: Meshcat, path) -> Path:
    """Publishes ``meshcat``'s recording (so the page replays it) and writes the
    visualizer's self-contained HTML snapshot to ``path`` atomically. Raises
    RuntimeError if the page would fetch anything from the network."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"{path}: a recording is written as HTML; the name must end in .html")
    meshcat.PublishRecording()
    html = meshcat.StaticHtml()
    external = external_resources(html)
    if external:
        raise RuntimeError(f"{path}: Meshcat's static HTML would load {external}; "
                           f"it would not replay offline")
    atomic_write_text(path, html)
    return path
