"""argparse value types for numbers: finite, in a stated range, in one line when not.

Every numeric option of the ``tilenet`` commands is parsed by one of these, so
``nan``, ``inf``, ``-1`` or ``1e308`` where they make no sense are refused by
argparse before any work starts — ``argument --max-time: must be a number of
seconds > 0 (up to 1e+06), got 'nan'``, exit code 2 — instead of reaching a
loop that never ends or a message encoder that raises.

* :func:`number` — a float in [lo, hi] (either end open or absent);
* :func:`integer` — an int in [lo, hi];
* :func:`wire_value` — a float in the range the wire protocol declares for a
  message field (``SetPose.r``: 0..500 mm), read from the message class itself;
* :func:`point` — ``X,Y`` in mm, both finite;
* :func:`input_file` — an existing regular file; :func:`output_file` — a file
  that can be written (its folder exists); :func:`make_output_dir` — a folder,
  created (for a command's ``run`` to call before any work).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

from firmware_proto.fields import F32
from firmware_proto.messages import Body

__all__ = [
    "creatable_output_file",
    "input_file",
    "integer",
    "make_output_dir",
    "number",
    "output_file",
    "point",
    "wire_value",
]


def _parse_float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _range_text(lo: float | None, hi: float | None, lo_open: bool, unit: str) -> str:
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        left = "(" if lo_open else "["
        return f"in {left}{lo:g}, {hi:g}]{u}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}{u}"
    if hi is not None:
        return f"<= {hi:g}{u}"
    return f"finite{u}"


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    unit: str = "",
    what: str = "a number",
) -> Callable[[str], float]:
    """A type for a finite float with ``lo ≤ x ≤ hi`` (``lo < x`` when ``lo_open``)."""
    expected = f"{what} {_range_text(lo, hi, lo_open, unit)}"

    def parse(text: str) -> float:
        x = _parse_float(text)
        ok = x is not None and math.isfinite(x)
        if ok and lo is not None:
            ok = x > lo if lo_open else x >= lo  # type: ignore[operator]
        if ok and hi is not None:
            ok = x <= hi  # type: ignore[operator]
        if not ok or x is None:
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text!r}")
        return x

    parse.__name__ = what
    return parse


def integer(
    lo: int | None = None, hi: int | None = None, *, what: str = "a whole number"
) -> Callable[[str], int]:
    """A type for an int with ``lo ≤ n ≤ hi``."""
    expected = f"{what} {_range_text(lo, hi, False, '')}"

    def parse(text: str) -> int:
        try:
            n = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text!r}") from None
        if (lo is not None and n < lo) or (hi is not None and n > hi):
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text!r}")
        return n

    parse.__name__ = what
    return parse


def wire_value(message: type[Body], field: str, *, what: str = "") -> Callable[[str], float]:
    """A type for a float within the range the protocol declares for ``message.field``."""
    spec = next((f for f in message.FIELDS if f.name == field), None)
    if not isinstance(spec, F32):
        raise TypeError(f"{message.__name__}.{field} is not a float field")
    lo, hi = float(spec.lo), float(spec.hi)
    unit = spec.unit
    label = what or f"{message.__name__}.{field}"

    def parse(text: str) -> float:
        x = _parse_float(text)
        if x is None or not (math.isfinite(x) and lo <= x <= hi):
            raise argparse.ArgumentTypeError(
                f"{label} must be in [{lo:.6g}, {hi:.6g}] {unit}, got {text!r}"
            )
        return x

    parse.__name__ = label
    return parse


def point(text: str) -> tuple[float, float]:
    """``"X,Y"`` (mm) → (x, y), both finite."""
    parts = text.split(",")
    values = [_parse_float(p.strip()) for p in parts] if len(parts) == 2 else []
    if len(values) != 2 or not all(v is not None and math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"expected X,Y in mm, two finite numbers (e.g. 150.5,-110.5), got {text!r}"
        )
    x, y = values
    assert x is not None
    assert y is not None
    return x, y


def input_file(text: str) -> Path:
    """An existing regular file (a TOML configuration, a calibration, a recording)."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"file not found: {text!r}")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"not a regular file (a folder?): {text!r}")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"cannot read {text!r} (permission)")
    return path


def output_file(text: str) -> Path:
    """A file to write: its folder must exist and be writable, and it is not a folder."""
    path = _not_a_folder(text)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"folder {str(folder)!r} does not exist (for {text!r})")
    return _writable_in(folder, path)


def creatable_output_file(text: str) -> Path:
    """A file to write whose missing folders the writer creates: the nearest folder
    that exists must be writable, and nothing on the way may be a file."""
    path = _not_a_folder(text)
    folder = path.absolute().parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{str(folder)!r} is a file, not a folder (for {text!r})")
    return _writable_in(folder, path)


def _not_a_folder(text: str) -> Path:
    """``text`` as a path to write a file at (an ArgumentTypeError if it is a folder)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    return path


def _writable_in(folder: Path, path: Path) -> Path:
    """``path``, once ``folder`` (where it goes) is writable (else an ArgumentTypeError)."""
    if not os.access(folder, os.W_OK):
        raise argparse.ArgumentTypeError(f"cannot write in folder {str(folder)!r} (permission)")
    return path


def make_output_dir(path: Path, flag: str) -> Path:
    """Create folder ``path`` (and its parents); an error names ``flag`` (a UsageError)."""
    from apps.cli import UsageError

    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(
            f"{flag} {path}: cannot create the folder ({exc.strerror or exc})"
        ) from None
    if not os.access(path, os.W_OK):
        raise UsageError(f"{flag} {path}: cannot write in the folder (permission)")
    return path
