"""Field codecs: the declared type, unit and range of every message field.

A message class declares each field once, as an annotation carrying its
codec: ``delta: Annotated[float, F32(-PI, PI, "rad", "azimuth …")]``.
Registration (:mod:`firmware_proto.messages`) binds each codec to its
attribute name (:meth:`Field.named`) and derives the class's ``FIELDS``, in
declaration order: the order on the wire. Construction runs every
field's :meth:`Field.check`, which validates and normalises (floats are rounded
to IEEE-754 binary32 *at construction*, so ``decode(encode(m)) == m`` holds
exactly; lists become tuples; ints become their IntEnum). The same checks run on
decoded bodies, so a peer can never hand the application an out-of-range value.

Speed: besides :meth:`Field.check` (the reference, which also words the error),
each field gives :meth:`Field.inline`, the same acceptance test as Python source.
:mod:`firmware_proto.messages` splices those into one straight-line function per
message type, so the decode hot path pays one call per body rather than one per
field. The inline test only *accepts*; on anything it does not accept the
generated code falls back to the ``check`` path, which raises the error.
"""

from __future__ import annotations

import copy
import enum
import struct
from dataclasses import dataclass
from typing import Any, Self

from firmware_proto.errors import MessageValueError

__all__ = [
    "F32",
    "Bool",
    "Boolx",
    "Bytes",
    "Enum",
    "F32x3",
    "Field",
    "Inline",
    "Str",
    "UInt",
    "UIntx",
    "f32",
]

_F32 = struct.Struct("<f")
_F32x3 = struct.Struct("<3f")


def f32(x: float) -> float:
    """``x`` rounded to the nearest IEEE-754 binary32 value."""
    return float(_F32.unpack(_F32.pack(x))[0])


@dataclass(frozen=True, slots=True)
class Inline:
    """One field's acceptance test as source, for a generated body builder.

    ``lines`` are statements over the local variable holding the value; each
    executes the builder's ``reject`` statement (fall back to the checked path)
    unless the value is accepted. Accepting MUST imply that :meth:`Field.check`
    accepts the same value and returns ``value``. ``floats`` names locals the
    builder rounds to binary32 after all tests (one ``struct`` call for every
    float of the body); ``value`` is the normalised value's expression, read
    after rounding; ``same`` says it is always the input object itself (so a
    constructor need not store it again).
    """

    lines: tuple[str, ...]
    value: str
    floats: tuple[str, ...] = ()
    same: bool = False


class Field:
    """One positional field of a message body: its wire type, unit, range and meaning.

    Built without a name (it sits in the annotation of the attribute that names
    it); registration stores a named copy in the class's FIELDS.
    """

    kind: str = "?"

    def __init__(self, unit: str, doc: str) -> None:
        self.name = ""
        self.unit = unit
        self.doc = doc

    def named(self, name: str) -> Self:
        """A copy of this field bound to attribute ``name`` (one codec may serve many)."""
        out = copy.copy(self)
        out.name = name
        return out

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name or '(unbound)'}: {self.signature()}>"

    def check(self, owner: str, value: Any) -> Any:
        """Validate ``value``; return the normalised value or raise MessageValueError."""
        raise NotImplementedError

    def wire(self, value: Any) -> Any:
        """The msgpack-ready form of a (normalised) value."""
        return value

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        """Source accepting the value in local ``v`` (see :class:`Inline`).

        Constants the source needs are added to the namespace ``ns`` under names
        prefixed with ``v``; the builder defines ``owner`` (the message class
        name). This default calls :meth:`check`, which raises on a bad value just
        as the fallback would (every earlier field has passed by then).
        """
        ns[f"{v}_check"] = self.check
        return Inline((f"{v} = {v}_check(owner, {v})",), v)

    def signature(self) -> str:
        """Canonical text of the field's wire contract (feeds the schema fingerprint)."""
        return f"{self.name}:{self.kind}"

    def range_text(self) -> str:
        """Human-readable range for the spec tables."""
        return ""


class F32(Field):
    """A float carried as msgpack float32, ``lo ≤ x ≤ hi`` (after rounding to binary32)."""

    kind = "f32"

    def __init__(self, lo: float, hi: float, unit: str, doc: str) -> None:
        super().__init__(unit, doc)
        self.lo = f32(lo)
        self.hi = f32(hi)

    def check(self, owner: str, value: Any) -> float:
        t = type(value)
        if t is not float and t is not int:
            raise MessageValueError(owner, self.name, "a float", value)
        if not (self.lo <= value <= self.hi):  # also rejects NaN; ints compare exactly
            raise MessageValueError(
                owner, self.name, f"{self.lo!r}..{self.hi!r} {self.unit}", value
            )
        q: float = _F32.unpack(_F32.pack(value))[0]
        return q

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        ns[f"{v}_lo"], ns[f"{v}_hi"] = self.lo, self.hi
        return Inline((_float_test(v, reject),), v, floats=(v,))

    def signature(self) -> str:
        return f"{self.name}:f32[{self.lo!r},{self.hi!r}]"

    def range_text(self) -> str:
        """The bounds exactly as the receiver applies them: binary32 values, each
        printed as the shortest decimal that rounds back to it (π → 3.1415927)."""
        return f"[{f32_text(self.lo)}, {f32_text(self.hi)}]"


def f32_text(value: float) -> str:
    """The shortest decimal (≤ 9 significant digits) whose binary32 rounding is ``value``."""
    for digits in range(1, 10):
        text = f"{value:.{digits}g}"
        if f32(float(text)) == value:
            return text
    return f"{value:.9g}"


class F32x3(F32):
    """Three float32 values (one per leg, legs 1..3), each ``lo ≤ x ≤ hi``."""

    kind = "f32x3"

    def check(self, owner: str, value: Any) -> tuple[float, float, float]:  # type: ignore[override]
        t = type(value)
        if (t is not tuple and t is not list) or len(value) != 3:
            raise MessageValueError(owner, self.name, "3 floats", value)
        lo, hi = self.lo, self.hi
        try:
            a, b, c = _F32x3.unpack(_F32x3.pack(*value))
        except (struct.error, OverflowError, TypeError):
            raise MessageValueError(owner, self.name, "3 floats", value) from None
        for v in value:
            t = type(v)
            if (t is not float and t is not int) or not (lo <= v <= hi):
                raise MessageValueError(owner, self.name, f"3 floats in {lo!r}..{hi!r}", value)
        return (a, b, c)

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        ns[f"{v}_lo"], ns[f"{v}_hi"] = self.lo, self.hi
        parts = (f"{v}_0", f"{v}_1", f"{v}_2")
        return Inline(
            (
                _sequence_test(v, 3, reject),
                f"{', '.join(parts)} = {v}",
                *(_float_test(p, reject, bounds=v) for p in parts),
            ),
            f"({', '.join(parts)})",
            floats=parts,
        )

    def signature(self) -> str:
        return f"{self.name}:f32x3[{self.lo!r},{self.hi!r}]"


class UInt(Field):
    """An unsigned integer ``lo ≤ n ≤ hi``."""

    kind = "uint"

    def __init__(self, lo: int, hi: int, unit: str, doc: str) -> None:
        super().__init__(unit, doc)
        self.lo = lo
        self.hi = hi

    def check(self, owner: str, value: Any) -> int:
        if type(value) is not int or not (self.lo <= value <= self.hi):
            raise MessageValueError(owner, self.name, f"an int in {self.lo}..{self.hi}", value)
        return value

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        ns[f"{v}_lo"], ns[f"{v}_hi"] = self.lo, self.hi
        return Inline(
            (f"if type({v}) is not int or not {v}_lo <= {v} <= {v}_hi: {reject}",), v, same=True
        )

    def signature(self) -> str:
        return f"{self.name}:uint[{self.lo},{self.hi}]"

    def range_text(self) -> str:
        return f"{self.lo}..{self.hi}"


class UIntx(UInt):
    """A fixed-length tuple of unsigned integers, each ``lo ≤ n ≤ hi``."""

    kind = "uintx"

    def __init__(self, count: int, lo: int, hi: int, unit: str, doc: str) -> None:
        super().__init__(lo, hi, unit, doc)
        self.count = count

    def check(self, owner: str, value: Any) -> tuple[int, ...]:  # type: ignore[override]
        t = type(value)
        if (t is not tuple and t is not list) or len(value) != self.count:
            raise MessageValueError(owner, self.name, f"{self.count} ints", value)
        lo, hi = self.lo, self.hi
        for v in value:
            if type(v) is not int or not (lo <= v <= hi):
                raise MessageValueError(owner, self.name, f"{self.count} ints in {lo}..{hi}", value)
        return tuple(value)

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        ns[f"{v}_lo"], ns[f"{v}_hi"] = self.lo, self.hi
        return Inline(
            (
                _sequence_test(v, self.count, reject),
                f"for {v}_x in {v}:",
                f"    if type({v}_x) is not int or not {v}_lo <= {v}_x <= {v}_hi: {reject}",
            ),
            f"tuple({v})",
        )

    def signature(self) -> str:
        return f"{self.name}:uint{self.count}[{self.lo},{self.hi}]"

    def range_text(self) -> str:
        return f"{self.count} × {self.lo}..{self.hi}"


class Bool(Field):
    """A msgpack boolean (an integer is not accepted)."""

    kind = "bool"

    def __init__(self, doc: str) -> None:
        super().__init__("", doc)

    def check(self, owner: str, value: Any) -> bool:
        if type(value) is not bool:
            raise MessageValueError(owner, self.name, "a bool", value)
        return value

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        return Inline((f"if type({v}) is not bool: {reject}",), v, same=True)

    def range_text(self) -> str:
        return "false/true"


class Boolx(Field):
    """A fixed-length tuple of booleans."""

    kind = "boolx"

    def __init__(self, count: int, doc: str) -> None:
        super().__init__("", doc)
        self.count = count

    def check(self, owner: str, value: Any) -> tuple[bool, ...]:
        t = type(value)
        if (t is not tuple and t is not list) or len(value) != self.count:
            raise MessageValueError(owner, self.name, f"{self.count} bools", value)
        if any(type(v) is not bool for v in value):
            raise MessageValueError(owner, self.name, f"{self.count} bools", value)
        return tuple(value)

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        return Inline(
            (
                _sequence_test(v, self.count, reject),
                f"for {v}_x in {v}:",
                f"    if type({v}_x) is not bool: {reject}",
            ),
            f"tuple({v})",
        )

    def signature(self) -> str:
        return f"{self.name}:bool{self.count}"

    def range_text(self) -> str:
        return f"{self.count} × false/true"


class Enum(Field):
    """An IntEnum member carried as its integer value, optionally limited to ``members``."""

    kind = "enum"

    def __init__(
        self,
        enum_cls: type[enum.IntEnum],
        doc: str,
        members: tuple[enum.IntEnum, ...] | None = None,
    ) -> None:
        super().__init__("", doc)
        self.enum_cls = enum_cls
        self.members: tuple[enum.IntEnum, ...] = tuple(enum_cls) if members is None else members

    def check(self, owner: str, value: Any) -> enum.IntEnum:
        if type(value) is not int and not isinstance(value, self.enum_cls):
            raise MessageValueError(owner, self.name, f"a {self.enum_cls.__name__}", value)
        try:
            member = self.enum_cls(value)
        except ValueError:
            member = None
        if member is None or member not in self.members:
            raise MessageValueError(
                owner, self.name, f"one of {[int(m) for m in self.members]}", value
            )
        return member

    def wire(self, value: Any) -> int:
        return int(value)

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        # A dict of the allowed members replaces EnumType.__call__, the slow part of
        # check(); an IntEnum member hashes and compares as its int, so both look up.
        ns[f"{v}_members"] = {int(m): m for m in self.members}
        ns[f"{v}_cls"] = self.enum_cls
        return Inline(
            (
                f"{v} = {v}_members.get({v}) if type({v}) is int or type({v}) is {v}_cls else None",
                f"if {v} is None: {reject}",
            ),
            v,
        )

    def signature(self) -> str:
        members = ",".join(f"{m.name}={int(m)}" for m in self.members)
        return f"{self.name}:enum[{members}]"

    def range_text(self) -> str:
        return ", ".join(f"{m.name}={int(m)}" for m in self.members)


class Bytes(Field):
    """A msgpack bin of at most ``max_len`` bytes."""

    kind = "bytes"

    def __init__(self, max_len: int, doc: str) -> None:
        super().__init__("", doc)
        self.max_len = max_len

    def check(self, owner: str, value: Any) -> bytes:
        if type(value) is not bytes or len(value) > self.max_len:
            raise MessageValueError(owner, self.name, f"bytes of length ≤ {self.max_len}", value)
        return value

    def inline(self, v: str, ns: dict[str, Any], reject: str) -> Inline:
        return Inline(
            (f"if type({v}) is not bytes or len({v}) > {self.max_len}: {reject}",), v, same=True
        )

    def signature(self) -> str:
        return f"{self.name}:bytes[{self.max_len}]"

    def range_text(self) -> str:
        return f"≤ {self.max_len} bytes"


class Str(Field):
    """A msgpack str of at most ``max_len`` UTF-8 bytes."""

    kind = "str"

    def __init__(self, max_len: int, doc: str) -> None:
        super().__init__("", doc)
        self.max_len = max_len

    def check(self, owner: str, value: Any) -> str:
        if type(value) is not str or len(value.encode("utf-8", "surrogatepass")) > self.max_len:
            raise MessageValueError(owner, self.name, f"str of ≤ {self.max_len} UTF-8 bytes", value)
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            raise MessageValueError(owner, self.name, "valid UTF-8 text", value) from None
        return value

    def signature(self) -> str:
        return f"{self.name}:str[{self.max_len}]"

    def range_text(self) -> str:
        return f"≤ {self.max_len} UTF-8 bytes"


def _float_test(v: str, reject: str, bounds: str | None = None) -> str:
    # Same test as F32.check: float or int (bool is neither), lo ≤ x ≤ hi (False for NaN).
    b = bounds or v
    return (
        f"if (type({v}) is not float and type({v}) is not int) or not {b}_lo <= {v} <= {b}_hi:"
        f" {reject}"
    )


def _sequence_test(v: str, count: int, reject: str) -> str:
    # Same test as the checks of the tuple fields: a tuple or list of exactly ``count``.
    return f"if (type({v}) is not tuple and type({v}) is not list) or len({v}) != {count}: {reject}"
