"""Benchmark: ``tilenet sim serve`` on large arrays — start-up, --duration, SIGTERM, Ctrl-C.

Usage: ``python bench/large_serve.py [--out out/bench] [--sizes 16,32,64] [--rest 3]
[--duration 2]``

For each N×N, three runs of ``python -m apps.cli sim serve --array NxN`` (a real
pty is created by the server; nothing connects to it):

* **SIGTERM**: wait until the pty path is printed (``ready_s`` after the start),
  let it serve ``--rest`` s, send SIGTERM; ``stop_s`` = signal → process exit;
* **SIGINT** (Ctrl-C): the same with SIGINT;
* **--duration D**: ``overrun_s`` = (exit − ready) − D: how late it stops on its own;
* **SIGTERM during start-up**: sent 0.5 s after the start (before the path is
  printed for large N); ``stop_s`` = signal → exit.

Each stop must end with exit status 0 and the summary line (``stopped; … closed
energised, holding``). Wall-clock figures on a shared machine; the load average
is recorded. Writes ``<out>/large_serve.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "apps.cli", "sim", "serve"]


def _start(n: int, *extra: str) -> tuple[subprocess.Popen[str], float, threading.Event]:
    proc = subprocess.Popen(
        [*CLI, "--array", f"{n}x{n}", *extra],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t0 = time.perf_counter()
    ready = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("/dev/"):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    return proc, t0, ready


def _finish(proc: subprocess.Popen[str], timeout: float) -> tuple[int | None, str, float]:
    t = time.perf_counter()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None, "killed after timeout", time.perf_counter()
    assert proc.stderr is not None
    err = proc.stderr.read()
    del t
    return proc.returncode, err.strip().splitlines()[-1] if err.strip() else "", time.perf_counter()


def signal_run(n: int, signum: int, rest: float, timeout: float) -> dict[str, Any]:
    proc, t0, ready = _start(n, "--duration", "3600")
    if not ready.wait(timeout):
        proc.kill()
        proc.wait()
        return {"ready_s": None, "error": "never ready"}
    ready_s = time.perf_counter() - t0
    time.sleep(rest)
    ts = time.perf_counter()
    proc.send_signal(signum)
    code, last, te = _finish(proc, timeout)
    return {"ready_s": ready_s, "stop_s": te - ts, "exit": code, "last_line": last}


def duration_run(n: int, duration: float, timeout: float) -> dict[str, Any]:
    proc, t0, ready = _start(n, "--duration", str(duration))
    if not ready.wait(timeout):
        proc.kill()
        proc.wait()
        return {"ready_s": None, "error": "never ready"}
    tr = time.perf_counter()
    code, last, te = _finish(proc, timeout + duration)
    return {
        "ready_s": tr - t0,
        "duration_s": duration,
        "overrun_s": te - tr - duration,
        "exit": code,
        "last_line": last,
    }


def startup_signal_run(n: int, after: float, timeout: float) -> dict[str, Any]:
    proc, _, ready = _start(n, "--duration", "3600")
    time.sleep(after)
    was_ready = ready.is_set()
    ts = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    code, last, te = _finish(proc, timeout)
    return {"signal_after_s": after, "was_ready": was_ready, "stop_s": te - ts, "exit": code,
            "last_line": last}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--sizes", default="16,32,64")
    parser.add_argument("--rest", type=float, default=3.0)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--label", default="run")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    rows = []
    for n in sizes:
        row = {
            "n": n,
            "sigterm": signal_run(n, signal.SIGTERM, args.rest, args.timeout),
            "sigint": signal_run(n, signal.SIGINT, args.rest, args.timeout),
            "duration": duration_run(n, args.duration, args.timeout),
            "sigterm_at_startup": startup_signal_run(n, 0.5, args.timeout),
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"large_serve_{args.label}.json"
    path.write_text(
        json.dumps(
            {"benchmark": "large_serve", "load_average": os.getloadavg(), "sizes": rows}, indent=2
        )
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
