"""The viewer's HTML page: one self-contained file, the timeline and the assets inlined.

The template (``assets/page.html``) holds three markers that are replaced, in this order, by the
stylesheet (``assets/viewer.css``), the script (``assets/viewer.js``) and the timeline
(:func:`anticipate.app.viewer.data.build_timeline`) as JSON in a ``<script
type="application/json">`` block, every ``<`` of which is written ``\\u003c`` so that no text of
the run can close the block. The page loads nothing else: it opens from disk without a network.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from anticipate.errors import UserError

__all__ = ["page_html", "write_page"]

_ASSETS = "anticipate.app.viewer.assets"


def _asset(name: str) -> str:
    return resources.files(_ASSETS).joinpath(name).read_text(encoding="utf-8")


def page_html(timeline: dict) -> str:
    """The page of a timeline, as text."""
    data = json.dumps(timeline, ensure_ascii=False, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    page = _asset("page.html")
    for marker, text in (("/*VIEWER_CSS*/", _asset("viewer.css")), ("/*VIEWER_JS*/", _asset("viewer.js"))):
        page = page.replace(marker, text, 1)
    head, sep, tail = page.partition("/*VIEWER_TIMELINE*/")
    if not sep:
        raise RuntimeError("the viewer's page template has no place for the timeline")
    return head + data + tail


def write_page(timeline: dict, path: str | Path) -> int:
    """Writes the page of a timeline to ``path``; returns its size in bytes.

    Raises:
        UserError: The file cannot be written (one line).
    """
    path = Path(path)
    data = page_html(timeline).encode("utf-8")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    except OSError as exc:
        raise UserError(f"{path}: cannot write: {exc.strerror}") from None
    return len(data)
