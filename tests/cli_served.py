"""A served array for CLI tests: ``tilenet sim serve`` in a subprocess on a real pty.

:class:`ServedArray` starts the console script (``python -m apps.cli``), reads the
pty path (and, with an object, the NatNet URL) from its stdout, and stops it with
SIGINT on exit (its own summary line is kept in :attr:`ServedArray.stderr`).
:func:`tilenet` runs another ``tilenet`` subprocess against it.
"""

from __future__ import annotations

import queue
import signal
import socket
import subprocess
import sys
import threading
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
        self._lines: queue.Queue[str] = queue.Queue()

    def _line(self) -> str:
        """The next stdout line (a reader thread: a buffered readline would hide the
        second of two lines printed together from ``select``)."""
        try:
            line = self._lines.get(timeout=self.start_timeout_s)
        except queue.Empty:
            raise AssertionError(
                f"tilenet sim serve {' '.join(self.args)} printed nothing"
            ) from None
        if not line:
            raise AssertionError(f"tilenet sim serve {' '.join(self.args)} ended")
        return line.strip()

    def _read_stdout(self) -> None:
        assert self.proc is not None
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.put(line)
        self._lines.put("")

    def __enter__(self) -> ServedArray:
        self.proc = popen("sim", "serve", *self.args)
        threading.Thread(target=self._read_stdout, daemon=True).start()
        try:
            self.port = self._line()
            assert self.port.startswith("/dev/"), self.port
            if "--object" in self.args:
                self.tracker = self._line()
                assert self.tracker.startswith("natnet://"), self.tracker
        except AssertionError as exc:
            self.stop()  # never leave it running
            raise AssertionError(f"{exc}; its stderr: {self.stderr}") from None
        return self

    def stop(self) -> int:
        """SIGINT, wait; the exit status (the summary goes to :attr:`stderr`)."""
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        assert self.proc.stderr is not None
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.stderr = self.proc.stderr.read()
        return int(self.proc.returncode)

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
