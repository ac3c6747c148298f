"""Fuzz target for firmware_proto.Decoder: parse, or return a ProtocolError, nothing else.

Modes::

    python fuzz/fuzz_decoder.py [atheris args] [CORPUS_DIR]   # coverage-guided (atheris)
    python fuzz/fuzz_decoder.py --hypothesis [--examples N]   # no atheris needed
    python fuzz/fuzz_decoder.py --seed-corpus DIR             # write golden frames to DIR

The first input byte picks how the rest is split into ``feed`` calls, so the
fuzzer also explores frames cut across writes. Every decoded message must
re-encode to a frame of its ``frame_len`` that decodes to an equal message, and
``codec.with_hops`` on that frame must equal a re-encode with the hops changed.
Any exception escaping ``check_input`` is a bug (atheris reports it with the input that caused it).
atheris is the optional ``fuzz`` extra (``pip install -e '.[fuzz]'``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import firmware_proto as fp
from firmware_proto.codec import MAX_ENCODED_BYTES, with_hops
from firmware_proto.vectors import load_golden


def check_input(data: bytes) -> None:
    """Feed ``data`` to a fresh Decoder and check the decoder's contract."""
    if not data:
        return
    step = data[0] or 1
    payload = data[1:]
    d = fp.Decoder()
    for k in range(0, len(payload), step):
        for item in d.feed(payload[k : k + step]):
            if isinstance(item, fp.Message):
                _check_message(item)
            elif not isinstance(item, fp.ProtocolError):
                raise AssertionError(f"decoder returned {type(item).__name__}")
        if d.buffered > MAX_ENCODED_BYTES:
            raise AssertionError(f"buffer grew to {d.buffered} bytes")
    counted = sum(d.counters.values())
    if counted < 0:
        raise AssertionError("negative counters")


def _check_message(item: fp.Message) -> None:
    # A decoded message re-encodes to a frame of the length it arrived in that
    # decodes to an equal message; the forwarder's surgery equals a re-encode.
    frame = fp.encode(item)
    if item.frame_len != len(frame):
        raise AssertionError(f"frame_len {item.frame_len}, re-encoded {len(frame)} bytes")
    (again,) = fp.Decoder().feed(frame)
    if again != item:
        raise AssertionError(f"re-encode changed {item!r} into {again!r}")
    hops = (item.hops + 1) & 0xFF
    if with_hops(frame, hops) != fp.encode(dataclasses.replace(item, hops=hops)):
        raise AssertionError(f"with_hops({hops}) differs from a re-encode of {item!r}")


def seed_corpus(directory: Path) -> int:
    """Write each golden frame (with a split-selector byte) as one corpus file."""
    directory.mkdir(parents=True, exist_ok=True)
    for i, v in enumerate(load_golden()):
        (directory / f"golden_{i:02d}_{v['name']}").write_bytes(
            b"\x07" + bytes.fromhex(v["frame_hex"])
        )
    return 0


def run_hypothesis(examples: int) -> int:
    """Run check_input on hypothesis-generated inputs (golden frames mutated and raw bytes)."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    frames = [bytes.fromhex(v["frame_hex"]) for v in load_golden()]

    @st.composite
    def mutated(draw: st.DrawFn) -> bytes:
        out = bytearray(b"".join(draw(st.lists(st.sampled_from(frames), min_size=1, max_size=4))))
        for _ in range(draw(st.integers(0, 6))):
            pos = draw(st.integers(0, len(out) - 1))
            out[pos] = draw(st.integers(0, 255))
        return bytes([draw(st.integers(1, 64))]) + bytes(out)

    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.one_of(st.binary(max_size=1200), mutated()))
    def target(data: bytes) -> None:
        check_input(data)

    target()
    print(f"hypothesis: {examples} examples, no contract violation")
    return 0


def main() -> int:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], add_help=True)
    p.add_argument("--hypothesis", action="store_true", help="run without atheris")
    p.add_argument("--examples", type=int, default=20_000)
    p.add_argument("--seed-corpus", type=Path, metavar="DIR")
    args, rest = p.parse_known_args()
    if args.seed_corpus:
        return seed_corpus(args.seed_corpus)
    if args.hypothesis:
        return run_hypothesis(args.examples)
    try:
        import atheris
    except ImportError:
        print("atheris is not installed: pip install -e '.[fuzz]', or use --hypothesis")
        return 2
    atheris.Setup([sys.argv[0], *rest], check_input)
    atheris.Fuzz()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
