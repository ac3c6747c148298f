"""``python -m firmware_proto.codegen c [--check] [--out DIR]``: write or check the C files."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from firmware_proto.codegen.c_files import GENERATED_DIR, generated_files

_ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> int:
    """Write the generated C files (or, with ``--check``, report stale ones); exit status."""
    parser = argparse.ArgumentParser(prog="python -m firmware_proto.codegen", description=__doc__)
    parser.add_argument("language", choices=["c"], help="what to generate (only C today)")
    parser.add_argument("--check", action="store_true", help="exit 1 if a committed file is stale")
    parser.add_argument(
        "--out",
        type=Path,
        default=_ROOT / GENERATED_DIR,
        help=f"output directory (default: {GENERATED_DIR} in the source tree)",
    )
    args = parser.parse_args(argv)
    stale = []
    for name, text in generated_files().items():
        path = args.out / name
        current = path.read_text(encoding="utf-8") if path.exists() else None
        if current == text:
            continue
        if args.check:
            stale.append(str(path))
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path}")
    if stale:
        print(
            "stale generated C files (run python -m firmware_proto.codegen c): " + ", ".join(stale),
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
