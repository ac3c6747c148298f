"""Code generators that read the message catalogue: ``python -m firmware_proto.codegen c``.

The C tile core in ``firmware/`` does not restate the wire contract: its message
structs, encoders and decoders, enums, bit values, limits and per-type schema tags
are generated from the same declarations as the Python catalogue
(:mod:`firmware_proto.messages`, :mod:`firmware_proto.enums`), as MAVLink generates
its C headers. ``--check`` exits 1 when the committed files are stale; a test runs it.
"""

from __future__ import annotations

from firmware_proto.codegen.c_files import GENERATED_DIR, generated_files

__all__ = ["GENERATED_DIR", "generated_files"]
