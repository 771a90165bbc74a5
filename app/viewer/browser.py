"""Headless Chromium for the viewer: the installed browser (Debian's ``chromium`` package), never a
download, started with its own flags.

:func:`chromium_command` is the command line both :func:`screenshot` (``anticipate view
--picture``) and the browser test start from; the page needs no GPU and no WebGL (``--disable-gpu``).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from anticipate.errors import UserError

__all__ = ["BROWSERS", "chromium_command", "find_chromium", "screenshot"]

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
"""The executables looked for on ``PATH``, in this order."""


def find_chromium() -> str | None:
    """The path of the installed Chromium, or None."""
    for name in BROWSERS:
        found = shutil.which(name)
        if found is not None:
            return found
    return None


def chromium_command(profile: str | Path, size: tuple[int, int] = (1400, 900)) -> list[str]:
    """Headless Chromium's command line (without the page): a fresh ``profile`` directory, a window
    of ``size`` pixels, no GPU, no sandbox (it runs as root in CI), nothing fetched on its own.

    Raises:
        UserError: No Chromium on ``PATH`` (one line, naming the package).
    """
    binary = find_chromium()
    if binary is None:
        raise UserError(f"no Chromium found (looked for {', '.join(BROWSERS)} on PATH): install Debian's "
                        "'chromium' package")
    return [binary, "--headless", "--disable-gpu", "--no-sandbox", "--hide-scrollbars", "--mute-audio",
            "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--force-device-scale-factor=1",
            f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}"]


def screenshot(page: str | Path, png: str | Path, at: float | None = None, size: tuple[int, int] = (1400, 900),
               timeout: float = 120.0) -> None:
    """A PNG of the viewer's page at ``at`` s of the run's clock (its start when None).

    Raises:
        UserError: No Chromium, or it wrote no picture (one line with its last message).
    """
    png = Path(png).resolve()
    url = Path(page).resolve().as_uri() + ("" if at is None else f"#t={at:g}")
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="anticipate-chromium-") as profile:
        cmd = chromium_command(profile, size) + [f"--screenshot={png}", "--virtual-time-budget=10000", url]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise UserError(f"{png}: Chromium did not take the picture: {exc}") from None
    if proc.returncode != 0 or not png.is_file():
        last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
        raise UserError(f"{png}: Chromium did not take the picture (exit {proc.returncode}): {last}")
