"""The C tile core and the Python agent answer the same script of frames the same way.

One tile, enumerated as the root on its USB port, is fed a script of requests covering
every handler family, refusals, latches, duplicates and intact-but-unusable frames; the
frames each implementation sends back for each input are decoded and compared. Poses
taken, Nack codes and details, config values, neighbour reports and Acks must be equal;
only what is the implementation's own (Info's firmware name and serial, measured state)
is left out, and a saturated φ is compared to 1e-5 rad.
"""

from __future__ import annotations

import importlib.util
import math
import subprocess
from typing import Any

from firmware_build import FIRMWARE, build

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST, LOCAL
from firmware_proto.codec import Decoder, encode, encode_frame, pack_body
from firmware_proto.contract import request_flags
from firmware_proto.enums import ConfigKey
from firmware_proto.header import PROTOCOL_VERSION, Flags, Header
from firmware_proto.messages import SCHEMA_TAGS

_TILE = 0x0000


def _bench() -> Any:
    spec = importlib.util.spec_from_file_location(
        "firmware_frames_bench", FIRMWARE / "bench" / "frames_per_second.py"
    )
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _Script:
    def __init__(self) -> None:
        self.frames: list[bytes] = []
        self.seq = 100

    def add(self, body: m.Body, dst: int = _TILE, *, seq: int | None = None) -> int:
        if seq is None:
            self.seq += 1
            seq = self.seq
        flags = Flags.NONE if dst == BROADCAST else request_flags(body)
        self.frames.append(encode(m.Message(body, seq=seq, src=HOST, dst=dst, flags=flags)))
        return seq

    def raw(self, version: int, type_id: int, schema: int, payload: bytes) -> None:
        self.seq += 1
        header = Header(
            version, type_id, schema, int(Flags.ACK_REQUESTED), self.seq, HOST, _TILE, 0, 128
        )
        self.frames.append(encode_frame(header, payload))


def _script() -> list[bytes]:
    s = _Script()
    s.add(m.Enumerate(0, 0, 0, 4, 4, epoch=0x5EED0001), dst=LOCAL)
    s.add(m.Ping(0xC0FFEE))
    s.add(m.GetNeighbours())
    s.add(m.GetCalibration())
    for key in ConfigKey:
        s.add(m.GetConfig(key))
    s.add(m.SetConfig(ConfigKey.VEL_MAX, 3.0))
    s.add(m.SetConfig(ConfigKey.ACC_MAX, 5000.0))  # outside its range
    s.add(m.SetConfig(ConfigKey.THETA_MIN, 1.2))  # not below THETA_MAX... at 1.2217 it is
    s.add(m.SetConfig(ConfigKey.THETA_MIN, 1.22))  # the legs are outside the new limits
    s.add(m.SetPose(0.4, 0.1, 95.0))
    s.add(m.SetPose(0.0, 0.0, 200.0))  # unreachable
    s.add(m.SetPose(math.pi / 6, math.pi / 4, 90.0, saturate=True))
    s.add(m.SetJointAngles((1.3, 0.6, 0.6)))
    s.add(m.SetJointAngles((0.6, -0.1, 0.6)))
    s.add(m.SetJointAngles((0.6, 0.6, 0.7)))
    s.add(m.StagePose(0.0, 0.1, 90.0, batch=7))
    s.add(m.Commit(8, 0))  # nothing staged under 8
    s.add(m.Commit(7, 1000))
    dup = s.add(m.SetPose(1.0, 0.05, 100.0))
    s.add(m.SetPose(1.0, 0.05, 100.0), seq=dup)  # a retransmission: the same PoseTaken
    s.add(m.SetPose(2.0, 0.05, 100.0), seq=dup)  # another request under that seq: new
    s.add(m.Vibrate(0.0, 10.0))
    s.add(m.StreamState(0.0))
    s.add(m.Stop())
    s.add(m.Hold())
    s.add(m.EmergencyStop())
    s.add(m.SetPose(0.0, 0.0, 90.0))  # latched
    s.add(m.Identify(2.0))  # not motion: acked while latched
    s.add(m.Resume())
    s.add(m.Identify(0.0))
    s.add(m.SetPose(0.0, 0.0, 90.0))
    s.add(m.Heartbeat(), dst=BROADCAST)
    s.add(m.Heartbeat())
    s.add(m.LinkDisable(2, disabled=True))
    s.add(m.LinkDisable(2, disabled=False))
    s.add(m.Ping(7), dst=0x0303)  # no route from a tile with no links: Nack NO_ROUTE
    ping = pack_body(m.Ping(5))
    s.raw(PROTOCOL_VERSION + 1, m.Ping.TYPE, SCHEMA_TAGS[m.Ping.TYPE], ping)
    s.raw(PROTOCOL_VERSION, m.Ping.TYPE, SCHEMA_TAGS[m.Ping.TYPE] ^ 0x5A, ping)
    s.raw(PROTOCOL_VERSION, 0xFE, 0, ping)
    s.raw(PROTOCOL_VERSION, m.Ping.TYPE, SCHEMA_TAGS[m.Ping.TYPE], b"\x92\x05\x05")
    s.raw(PROTOCOL_VERSION, m.Ping.TYPE, SCHEMA_TAGS[m.Ping.TYPE], b"\x91\xcd\x00\x05")  # uint16 5
    s.raw(PROTOCOL_VERSION, m.Ping.TYPE, SCHEMA_TAGS[m.Ping.TYPE], b"\x91\xd0\xff")  # int8 −1
    s.add(m.Enumerate(0, 0, 0, 4, 4, epoch=0x5EED0002), dst=LOCAL)  # re-enumerated: new epoch
    bad_crc = bytearray(encode(m.Message(m.Ping(9), seq=999, src=HOST, dst=_TILE)))
    bad_crc[-3] ^= 0x01
    s.frames.append(bytes(bad_crc))
    return s.frames


def _c_replies(frames: list[bytes]) -> list[list[bytes]]:
    tool = build("bench-tool") / "bench_tool"
    proc = subprocess.run(
        [str(tool), "--replies"],
        input="".join(f.hex() + "\n" for f in frames),
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return [[bytes.fromhex(x) for x in line.split()] for line in proc.stdout.splitlines()]


def _python_replies(frames: list[bytes]) -> list[list[bytes]]:
    tile = _bench().PythonTile()
    return [tile.feed(frame, i * 1e-4) for i, frame in enumerate(frames)]


def _comparable(frame: bytes) -> Any:
    (msg,) = Decoder().feed(frame)
    assert isinstance(msg, m.Message)
    body = msg.body
    if isinstance(body, m.Info):
        body = m.Info("-", body.protocol_version, body.schema_fingerprint, b"", body.capabilities)
    if isinstance(body, m.StateReport):
        return ("StateReport", msg.seq, msg.dst)
    if isinstance(body, m.PoseTaken) and body.saturated:
        return ("PoseTaken", msg.seq, round(body.delta, 6), round(body.phi, 5), body.r)
    return (type(body).__name__, msg.seq, msg.src, msg.dst, msg.flags, body)


def test_c_core_answers_the_script_as_the_python_agent_does() -> None:
    frames = _script()
    c, py = _c_replies(frames), _python_replies(frames)
    assert len(c) == len(py) == len(frames)
    answered = 0
    for i, (got, want) in enumerate(zip(c, py, strict=True)):
        assert [_comparable(f) for f in got] == [_comparable(f) for f in want], (i, got, want)
        answered += bool(want)
    assert answered >= len(frames) - 3  # all but the broadcast, the bad CRC, Enumerate's none
