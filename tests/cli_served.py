"""A served array for CLI tests: ``tilenet sim serve`` in a subprocess on a real pty.

:class:`ServedArray` starts the console script (``python -m apps.cli``), reads the
pty path (and, with an object, the NatNet URL) from its stdout, and stops it with
SIGINT on exit (its own summary line is kept in :attr:`ServedArray.stderr`).
:func:`tilenet` runs another ``tilenet`` subprocess against it.
"""

from __future__ import annotations

import select
import signal
import socket
import subprocess
import sys
from pathlib import Path
from types import TracebackType

REPO = Path(__file__).resolve().parents[1]
TILENET = [sys.executable, "-m", "apps.cli"]


def tilenet(*argv: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """``tilenet ARGV…`` to completion, output captured as text."""
    return subprocess.run(
        [*TILENET, *argv], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


def popen(*argv: str) -> subprocess.Popen[str]:
    """``tilenet ARGV…`` started, stdin/stdout/stderr piped as text."""
    return subprocess.Popen(
        [*TILENET, *argv],
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def free_udp_port_pair() -> int:
    """A UDP port P with P + 1 also free on 127.0.0.1 (the simulated Motive's two)."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a:
            a.bind(("127.0.0.1", 0))
            port = int(a.getsockname()[1])
            if port >= 65534:
                continue
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b:
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
                return port
    raise RuntimeError("no two consecutive free UDP ports")


class ServedArray:
    """``tilenet sim serve ARGS…`` for the length of a ``with`` block."""

    def __init__(self, *args: str, start_timeout_s: float = 60.0) -> None:
        self.args = args
        self.start_timeout_s = start_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.port = ""
        self.tracker = ""
        self.stderr = ""

    def _line(self) -> str:
        assert self.proc is not None
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], self.start_timeout_s)
        assert ready, f"tilenet sim serve {' '.join(self.args)} printed nothing"
        return self.proc.stdout.readline().strip()

    def __enter__(self) -> ServedArray:
        self.proc = popen("sim", "serve", *self.args)
        self.port = self._line()
        assert self.port.startswith("/dev/"), self.port
        if "--object" in self.args:
            self.tracker = self._line()
            assert self.tracker.startswith("natnet://"), self.tracker
        return self

    def stop(self) -> int:
        """SIGINT, wait; the exit status (the summary goes to :attr:`stderr`)."""
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            _, self.stderr = self.proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, self.stderr = self.proc.communicate()
        return int(self.proc.returncode)

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
