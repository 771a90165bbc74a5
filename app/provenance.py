"""Provenance: what every artifact a command writes says about how it was made.

Each artifact (``report.json``, a bench's JSON, the first line of a tick recording, the metadata
of the PNG and SVG pictures) carries one provenance record::

    {"format": "anticipate.report", "format_version": 1,
     "anticipate": {"version": "0.1.0", "git_revision": "880abd6...", "git_dirty": false},
     "scenario": {"name": "lab", "sha256": "..."}, "config_sha256": "...", "seed": 0,
     "packages": {"python": "3.12.1", "numpy": "...", "pybullet": "...", ...},
     "created": "2026-12-18T11:15:06Z"}

The hashes are of canonical JSON (sorted keys, no spaces) of the scenario file's parsed content
and of the full config, so two runs of the same inputs carry the same hashes wherever they ran;
the config itself goes into the artifacts that have room for it (the report, the bench JSON).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
import re
import subprocess
import time
from collections.abc import Mapping
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

from anticipate import __version__

__all__ = [
    "FORMAT_VERSIONS",
    "KEY_PACKAGES",
    "canonical_sha256",
    "git_revision",
    "package_versions",
    "provenance",
    "stamp_picture",
    "read_picture_provenance",
]

PICTURE_KEY = "anticipate-provenance"
"""The PNG text chunk (and the SVG comment's tag) that holds a picture's provenance."""

FORMAT_VERSIONS: dict[str, int] = {
    "anticipate.report": 1,
    "anticipate.bench": 1,
    "anticipate.ticks": 1,
    "anticipate.picture": 1,
    "anticipate.mcap": 1,
}
"""The version of each artifact format; raised whenever a format changes incompatibly."""

KEY_PACKAGES: tuple[str, ...] = (
    "numpy", "scipy", "pybullet", "py_trees", "opencv-python-headless", "pin", "ruckig", "trimesh",
    "filterpy", "pyyaml", "ros-jazzy-rclpy",
)
"""The distributions whose versions can change a run's results."""

_REPO_ROOT = Path(__file__).resolve().parent.parent


def canonical_sha256(value: Any) -> str:
    """SHA-256 of ``value`` as canonical JSON (dataclasses as dicts, sorted keys, no spaces)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


@cache
def git_revision() -> tuple[str, bool | None]:
    """``(revision, dirty)`` of the checkout the code runs from; ``("unknown", None)`` for an
    installed copy or a machine without git."""
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=_REPO_ROOT, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                cwd=_REPO_ROOT, capture_output=True, text=True, timeout=10,
                                check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown", None
    return rev or "unknown", bool(status.strip())


@cache
def package_versions() -> dict[str, str]:
    """Versions of Python and of :data:`KEY_PACKAGES` (``"not installed"`` where missing)."""
    out = {"python": platform.python_version()}
    for name in KEY_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def provenance(artifact: str, *, scenario: Any = None, scenario_name: str | None = None,
               config: Any = None, seed: int | None = None,
               extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The provenance record of one artifact.

    Args:
        artifact: Its format, a key of :data:`FORMAT_VERSIONS` (e.g. ``"anticipate.report"``).
        scenario: What the run's scenario was read from (a mapping or dataclass), hashed.
        scenario_name: The scenario's name or file.
        config: The config the run used (a dataclass or mapping), hashed.
        seed: The run's seed.
        extra: More fields (e.g. the command line).

    Raises:
        KeyError: ``artifact`` is not a known format.
    """
    revision, dirty = git_revision()
    record: dict[str, Any] = {
        "format": artifact,
        "format_version": FORMAT_VERSIONS[artifact],
        "anticipate": {"version": __version__, "git_revision": revision, "git_dirty": dirty},
        "scenario": {"name": scenario_name,
                     "sha256": canonical_sha256(scenario) if scenario is not None else None},
        "config_sha256": canonical_sha256(config) if config is not None else None,
        "seed": seed,
        "packages": package_versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if extra:
        record.update(extra)
    return record


def stamp_picture(path: str | Path, record: Mapping[str, Any]) -> bool:
    """Writes ``record`` into the picture at ``path``: a PNG gets a text chunk
    :data:`PICTURE_KEY`, an SVG a comment after its XML declaration. Other formats are left as
    they are.

    Returns:
        Whether the picture could hold it.
    """
    path = Path(path)
    text = json.dumps(dict(record), sort_keys=True)
    suffix = path.suffix.lower()
    if suffix == ".png":
        # Pillow comes with matplotlib; imported here so the module stays light for the benches
        from PIL import Image, PngImagePlugin

        with Image.open(path) as image:
            image.load()
            info = PngImagePlugin.PngInfo()
            for key, value in image.text.items() if hasattr(image, "text") else ():
                if key != PICTURE_KEY:
                    info.add_text(key, value)
            info.add_text(PICTURE_KEY, text)
            image.save(path, pnginfo=info)
        return True
    if suffix == ".svg":
        svg = path.read_text()
        # XML comments may not hold "--"; in JSON it can only stand inside a string, where the
        # escape \u002d reads back as "-"
        comment = f"<!-- {PICTURE_KEY}: {text.replace('--', '-' + chr(92) + 'u002d')} -->\n"
        declaration = re.match(r"<\?xml[^>]*\?>\s*", svg)
        at = declaration.end() if declaration else 0
        path.write_text(svg[:at] + comment + svg[at:])
        return True
    return False


def read_picture_provenance(path: str | Path) -> dict[str, Any] | None:
    """The provenance :func:`stamp_picture` wrote into a PNG or SVG; ``None`` when it has none."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".png":
        from PIL import Image

        with Image.open(path) as image:
            text = getattr(image, "text", {}).get(PICTURE_KEY)
        return None if text is None else dict(json.loads(text))
    if suffix == ".svg":
        found = re.search(rf"<!-- {PICTURE_KEY}: (.*?) -->", path.read_text())
        return None if found is None else dict(json.loads(found.group(1)))
    return None
