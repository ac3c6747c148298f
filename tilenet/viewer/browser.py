"""A screenshot of a local page in headless Chromium, over the DevTools pipe.

Rerun's web viewer is a WebAssembly app: Chromium's ``--screenshot`` flag
fires on the page's load event, long before the app has drawn anything. So
:func:`screenshot` drives Chromium over ``--remote-debugging-pipe`` (the
DevTools protocol as NUL-terminated JSON on file descriptors 3 and 4; no
network port, no extra package): open the page, wait ``settle_s``, then take
PNG screenshots until one shows a scene (:func:`image_is_blank`), or
``timeout_s`` passes.

Chromium runs with the flags for a machine without a GPU, a sandbox or a
network (software rendering; no background traffic). :func:`find_chromium`
returns its path or None; :class:`BrowserError` says what failed.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import io
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["BrowserError", "find_chromium", "image_is_blank", "screenshot"]

_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-pipe",
)


class BrowserError(RuntimeError):
    """Chromium could not be started, did not answer, or the page never drew."""


def find_chromium() -> str | None:
    """Path of a Chromium (Debian's ``chromium``, or ``chromium-browser``/``google-chrome``)."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def image_is_blank(png: bytes, *, min_fraction: float = 0.03) -> bool:
    """Whether a PNG shows no scene: fewer than ``min_fraction`` of its pixels are
    strongly coloured (HSV saturation > 0.25, value > 0.2). A loading page, an
    error page or the viewer's welcome screen is grey with a few coloured
    widgets; the tilenet scene's regions, plates, sheet and objects are
    coloured. Needs Pillow."""
    import numpy as np
    from PIL import Image

    with Image.open(io.BytesIO(png)) as img:
        hsv = np.asarray(img.convert("RGB").convert("HSV"), dtype=np.float64) / 255.0
    coloured = (hsv[..., 1] > 0.25) & (hsv[..., 2] > 0.2)
    return float(coloured.mean()) < min_fraction


class _Pipe:
    """The DevTools protocol over two pipes (see the module docstring)."""

    def __init__(self, to_browser: int, from_browser: int) -> None:
        self._w = to_browser
        self._r = from_browser
        self._buf = b""
        self._id = 0

    def close(self) -> None:
        for fd in (self._w, self._r):
            with contextlib.suppress(OSError):
                os.close(fd)

    def call(self, method: str, deadline: float, session: str | None = None, **params: Any) -> Any:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params}
        if session is not None:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self._buf:
                # Chromium sends events all the time: check the deadline on every read.
                left = deadline - time.monotonic()
                ready, _, _ = select.select([self._r], [], [], max(0.0, left))
                if not ready or left <= 0:
                    raise BrowserError(f"Chromium did not answer {method} in time")
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise BrowserError(f"Chromium closed the DevTools pipe during {method}")
                self._buf += chunk
            line, self._buf = self._buf.split(b"\0", 1)
            reply = json.loads(line)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message', reply['error'])}")
                return reply.get("result", {})


def _launch(
    chromium: str, profile: str, size: tuple[int, int]
) -> tuple[subprocess.Popen[bytes], _Pipe]:
    to_r, to_w = os.pipe()
    from_r, from_w = os.pipe()
    # Move the child's ends above 3 and 4 first, so that dup2 onto 3 and 4 cannot clobber them.
    hi_r = fcntl.fcntl(to_r, fcntl.F_DUPFD, 10)
    hi_w = fcntl.fcntl(from_w, fcntl.F_DUPFD, 10)
    os.close(to_r)
    os.close(from_w)

    def child_fds() -> None:
        os.dup2(hi_r, 3)
        os.dup2(hi_w, 4)

    args = [chromium, *_FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}"]
    try:
        proc = subprocess.Popen(
            [*args, "about:blank"],
            pass_fds=(3, 4),
            preexec_fn=child_fds,  # only two dup2 calls: safe before exec
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    finally:
        os.close(hi_r)
        os.close(hi_w)
    return proc, _Pipe(to_w, from_r)


def screenshot(
    url: str,
    out: str | Path,
    *,
    size: tuple[int, int] = (1600, 900),
    settle_s: float = 10.0,
    timeout_s: float = 180.0,
    chromium: str | None = None,
    min_fraction: float = 0.03,
) -> Path:
    """Save a PNG of ``url`` at ``out`` once it is not blank; returns ``out``.

    Not blank: :func:`image_is_blank` with ``min_fraction`` (a small scene in a
    large page colours less of it; Rerun's empty viewer colours 0.14 %).

    Raises :class:`BrowserError` when Chromium is missing or fails, or when every
    screenshot until ``timeout_s`` (s of wall time) was blank (the blank one is
    still saved, for a look).
    """
    exe = chromium or find_chromium()
    if exe is None:
        raise BrowserError("no Chromium found (Debian: apt-get install chromium)")
    deadline = time.monotonic() + timeout_s
    png = b""
    with tempfile.TemporaryDirectory(prefix="tilenet-chromium-") as profile:
        proc, pipe = _launch(exe, profile, size)
        try:
            pages = [
                t
                for t in pipe.call("Target.getTargets", deadline)["targetInfos"]
                if t["type"] == "page"
            ]
            if not pages:
                raise BrowserError("Chromium opened no page")
            session = pipe.call(
                "Target.attachToTarget", deadline, targetId=pages[0]["targetId"], flatten=True
            )["sessionId"]
            pipe.call("Page.navigate", deadline, session, url=url)
            time.sleep(min(settle_s, max(0.0, deadline - time.monotonic())))
            while True:
                shot = pipe.call("Page.captureScreenshot", deadline, session, format="png")
                png = base64.b64decode(shot["data"])
                blank = image_is_blank(png, min_fraction=min_fraction)
                if not blank or time.monotonic() + 3.0 > deadline:
                    break
                time.sleep(3.0)
        finally:
            with contextlib.suppress(BrowserError, OSError):
                pipe.call("Browser.close", time.monotonic() + 5.0)
            pipe.close()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    if image_is_blank(png, min_fraction=min_fraction):
        raise BrowserError(f"the page stayed blank for {timeout_s:.0f} s (saved {path})")
    return path
