"""A served array for CLI tests: ``tilenet sim serve`` in a subprocess on a real pty.

:class:`ServedArray` starts the console script (``python -m apps.cli``), reads the
pty path (and, with an object, the NatNet URL) from its stdout, and stops it with
SIGINT on exit (its own summary line is kept in :attr:`ServedArray.stderr`).
:func:`tilenet` runs another ``tilenet`` subprocess against it. :class:`LoopThread`
runs an asyncio server (a simulated Motive) on its own thread for an in-process
``main([...])`` to talk to.
"""

from __future__ import annotations

import asyncio
import queue
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import Self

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


class LoopThread:
    """An asyncio server on its own event loop and thread for a ``with`` block.

    A subclass's :meth:`serve` sets the server up, calls :meth:`started` once it
    can be reached, and runs until ``stop`` is set (on leaving the block).
    """

    def __init__(self) -> None:
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        await self.serve(self._stop)

    async def serve(self, stop: asyncio.Event) -> None:
        raise NotImplementedError

    def started(self) -> None:
        """Called by :meth:`serve`: the server is up (``__enter__`` returns)."""
        self._ready.set()

    def __enter__(self) -> Self:
        self._thread.start()
        assert self._ready.wait(10), f"{type(self).__name__} did not start within 10 s"
        return self

    def __exit__(self, *exc: object) -> None:
        assert self._loop is not None
        assert self._stop is not None
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)
