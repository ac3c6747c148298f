"""How each field kind of the catalogue becomes C: declaration, decoder and encoder lines.

One :class:`CField` per catalogue field. The C side uses the canonical msgpack
primitives of ``firmware/core/tn_msgpack.h`` (``tn_mp_get_*`` accept only the
canonical encoding a conforming sender produces; ``tn_mp_put_*`` write it), so a
generated decoder accepts a body exactly when re-encoding it gives the same bytes.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

from firmware_proto.fields import F32, Bool, Boolx, Bytes, Enum, F32x3, Field, Str, UInt, UIntx

__all__ = ["CField", "c_field", "c_float", "snake"]

_F32 = struct.Struct("<f")


def snake(name: str) -> str:
    """``SetPose`` → ``set_pose``; ``NOT_CAPABLE`` stays as it is lower-cased."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name).lower()


def c_float(x: float) -> str:
    """An exact C99 float literal (hex form) of binary32 ``x``, e.g. ``0x1.921fb6p+1f``."""
    (y,) = _F32.unpack(_F32.pack(x))
    if y != x:
        raise ValueError(f"{x!r} is not a binary32 value")
    if y == 0.0:
        return "0.0f"
    text = float.hex(y)  # e.g. '0x1.921fb60000000p+1'
    mantissa, exponent = text.split("p")
    mantissa = mantissa.rstrip("0").rstrip(".") if "." in mantissa else mantissa
    return f"{mantissa}p{exponent}f"


def _uint_type(hi: int) -> str:
    if hi <= 0xFF:
        return "uint8_t"
    if hi <= 0xFFFF:
        return "uint16_t"
    return "uint32_t"


@dataclass(frozen=True, slots=True)
class CField:
    """One field as C: ``decl`` (struct member lines), ``decode``/``encode`` (statements).

    Decode statements read from ``r`` into ``m->…`` and ``return false`` on anything
    not accepted; encode statements write ``m->…`` to ``w``. ``predicates`` are helper
    functions the decode lines call (enum membership tests).
    """

    decl: tuple[str, ...]
    decode: tuple[str, ...]
    encode: tuple[str, ...]
    predicates: tuple[str, ...] = ()


def _loop(count: int, body: str) -> str:
    return f"for (i = 0; i < {count}u; ++i) {{ {body} }}"


def c_field(owner: str, f: Field) -> CField:
    """The C form of field ``f`` of message ``owner`` (its C snake name)."""
    n = f.name
    fail = "return false;"
    if isinstance(f, F32x3):  # before F32: F32x3 is a subclass
        lo, hi = c_float(f.lo), c_float(f.hi)
        return CField(
            (f"float {n}[3]; /* {f.unit}, each in [{f.lo:.6g}, {f.hi:.6g}] */",),
            (
                f"if (!tn_mp_get_array(r, 3u)) {fail}",
                _loop(3, f"if (!tn_mp_get_f32(r, &m->{n}[i], {lo}, {hi})) {fail}"),
            ),
            ("tn_mp_put_array(w, 3u);", _loop(3, f"tn_mp_put_f32(w, m->{n}[i]);")),
        )
    if isinstance(f, F32):
        lo, hi = c_float(f.lo), c_float(f.hi)
        return CField(
            (f"float {n}; /* {f.unit or '-'}, [{f.lo:.6g}, {f.hi:.6g}] */",),
            (f"if (!tn_mp_get_f32(r, &m->{n}, {lo}, {hi})) {fail}",),
            (f"tn_mp_put_f32(w, m->{n});",),
        )
    if isinstance(f, UIntx):  # before UInt
        t = _uint_type(f.hi)
        return CField(
            (f"{t} {n}[{f.count}]; /* {f.unit or '-'}, each {f.lo}..{f.hi} */",),
            (
                f"if (!tn_mp_get_array(r, {f.count}u)) {fail}",
                _loop(
                    f.count,
                    f"if (!tn_mp_get_uint(r, &u, {f.lo}u, {f.hi}u)) {fail} m->{n}[i] = ({t})u;",
                ),
            ),
            (f"tn_mp_put_array(w, {f.count}u);", _loop(f.count, f"tn_mp_put_uint(w, m->{n}[i]);")),
        )
    if isinstance(f, UInt):
        t = _uint_type(f.hi)
        return CField(
            (f"{t} {n}; /* {f.unit or '-'}, {f.lo}..{f.hi} */",),
            (f"if (!tn_mp_get_uint(r, &u, {f.lo}u, {f.hi}u)) {fail}", f"m->{n} = ({t})u;"),
            (f"tn_mp_put_uint(w, m->{n});",),
        )
    if isinstance(f, Boolx):
        return CField(
            (f"bool {n}[{f.count}];",),
            (
                f"if (!tn_mp_get_array(r, {f.count}u)) {fail}",
                _loop(f.count, f"if (!tn_mp_get_bool(r, &m->{n}[i])) {fail}"),
            ),
            (f"tn_mp_put_array(w, {f.count}u);", _loop(f.count, f"tn_mp_put_bool(w, m->{n}[i]);")),
        )
    if isinstance(f, Bool):
        return CField(
            (f"bool {n};",),
            (f"if (!tn_mp_get_bool(r, &m->{n})) {fail}",),
            (f"tn_mp_put_bool(w, m->{n});",),
        )
    if isinstance(f, Enum):
        values = sorted(int(x) for x in f.members)
        pred = f"tn_is_{owner}_{n}"
        cases = " ".join(f"case {v}u:" for v in values)
        predicate = (
            f"static bool {pred}(uint32_t v)\n{{\n    switch (v) {{\n    {cases}\n"
            "        return true;\n    default:\n        return false;\n    }\n}\n"
        )
        names = ", ".join(f"{m.name}={int(m)}" for m in f.members)
        return CField(
            (f"uint8_t {n}; /* {f.enum_cls.__name__}: {names} */",),
            (
                f"if (!tn_mp_get_uint(r, &u, 0u, 255u) || !{pred}(u)) {fail}",
                f"m->{n} = (uint8_t)u;",
            ),
            (f"tn_mp_put_uint(w, m->{n});",),
            (predicate,),
        )
    if isinstance(f, Bytes):
        return CField(
            (f"uint8_t {n}_len;", f"uint8_t {n}[{f.max_len}]; /* msgpack bin, ≤ {f.max_len} */"),
            (f"if (!tn_mp_get_bin(r, m->{n}, {f.max_len}u, &m->{n}_len)) {fail}",),
            (f"tn_mp_put_bin(w, m->{n}, m->{n}_len);",),
        )
    if isinstance(f, Str):
        return CField(
            (
                f"uint8_t {n}_len;",
                f"char {n}[{f.max_len}]; /* UTF-8, ≤ {f.max_len} bytes, no NUL */",
            ),
            (f"if (!tn_mp_get_str(r, m->{n}, {f.max_len}u, &m->{n}_len)) {fail}",),
            (f"tn_mp_put_str(w, m->{n}, m->{n}_len);",),
        )
    raise TypeError(f"{owner}.{n}: no C mapping for field kind {type(f).__name__}")


def c_random(f: Field) -> tuple[str, ...]:
    """Statements filling ``m->…`` with a random in-range value from ``rng`` (tests only)."""
    n = f.name
    if isinstance(f, F32x3):
        lo, hi = c_float(f.lo), c_float(f.hi)
        return (f"for (i = 0; i < 3u; ++i) m->{n}[i] = tn_rng_f32(rng, {lo}, {hi});",)
    if isinstance(f, F32):
        return (f"m->{n} = tn_rng_f32(rng, {c_float(f.lo)}, {c_float(f.hi)});",)
    if isinstance(f, UIntx):
        t = _uint_type(f.hi)
        return (
            f"for (i = 0; i < {f.count}u; ++i) "
            f"m->{n}[i] = ({t})tn_rng_uint(rng, {f.lo}u, {f.hi}u);",
        )
    if isinstance(f, UInt):
        return (f"m->{n} = ({_uint_type(f.hi)})tn_rng_uint(rng, {f.lo}u, {f.hi}u);",)
    if isinstance(f, Boolx):
        return (f"for (i = 0; i < {f.count}u; ++i) m->{n}[i] = tn_rng_uint(rng, 0u, 1u) != 0u;",)
    if isinstance(f, Bool):
        return (f"m->{n} = tn_rng_uint(rng, 0u, 1u) != 0u;",)
    if isinstance(f, Enum):
        values = ", ".join(f"{int(x)}u" for x in f.members)
        count = len(f.members)
        return (
            f"{{ static const uint8_t members[{count}] = {{{values}}};",
            f"  m->{n} = members[tn_rng_uint(rng, 0u, {count - 1}u)]; }}",
        )
    if isinstance(f, Bytes):
        return (
            f"m->{n}_len = (uint8_t)tn_rng_uint(rng, 0u, {f.max_len}u);",
            f"for (i = 0; i < m->{n}_len; ++i) m->{n}[i] = (uint8_t)tn_rng_uint(rng, 0u, 255u);",
        )
    if isinstance(f, Str):
        return (f"m->{n}_len = tn_rng_utf8(rng, m->{n}, {f.max_len}u);",)
    raise TypeError(f"{n}: no random generator for field kind {type(f).__name__}")
