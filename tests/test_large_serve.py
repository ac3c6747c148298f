"""``tilenet sim serve --array 16x16`` on its pty stops on SIGTERM, Ctrl-C and --duration (slow).

The signal path of a large served array (issue 14): before, a shared ticker that
fell behind real time never yielded, so neither the signal handlers nor the
``--duration`` timeout ever ran. Each run must end by itself (the timeouts here
only guard against a hang; the time it takes is measured by
``bench/large_serve.py``), exit 0 and say every tile was left holding.
"""

from __future__ import annotations

import signal
import subprocess
import threading

import pytest

from tests.cli_served import popen

pytestmark = pytest.mark.slow

SIZE = "16x16"
SUMMARY_END = "256 of 256 tile(s) closed energised, holding"


def _served(*extra: str) -> tuple[subprocess.Popen[str], threading.Event]:
    proc = popen("sim", "serve", "--array", SIZE, *extra)
    ready = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("/dev/"):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    return proc, ready


def _end(proc: subprocess.Popen[str], timeout: float) -> tuple[int, str]:
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"sim serve --array {SIZE} did not stop within {timeout} s") from None
    assert proc.stderr is not None
    return int(proc.returncode), proc.stderr.read()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_served_16x16_array_stops_on_a_signal(signum: int) -> None:
    proc, ready = _served("--duration", "3600")
    try:
        assert ready.wait(120), "sim serve never printed its pty"
        proc.send_signal(signum)
        code, err = _end(proc, 60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, err
    assert err.strip().splitlines()[-1].endswith(SUMMARY_END), err


def test_a_served_16x16_array_stops_after_its_duration() -> None:
    proc, ready = _served("--duration", "2")
    try:
        assert ready.wait(120), "sim serve never printed its pty"
        code, err = _end(proc, 60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, err
    assert err.strip().splitlines()[-1].endswith(SUMMARY_END), err
