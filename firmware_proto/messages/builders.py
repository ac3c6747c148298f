"""The body builders: reference (checked) paths and the generated fast path.

Every body class gets two builders at registration: ``from_wire(items)``
(build from a decoded msgpack list) and ``__post_init__`` (validate after the
dataclass ``__init__``). The reference versions below run each field's
:meth:`~firmware_proto.fields.Field.check` in order; :func:`compile_builders`
generates equivalent straight-line code per class, which the codec's hot path
uses. ``tests/test_protocol_fastpath.py`` proves the two agree, errors included.
"""

from __future__ import annotations

import linecache
import struct
from collections.abc import Callable, Sequence
from operator import attrgetter
from typing import Any

from firmware_proto.fields import Field, Inline

__all__ = [
    "checked_from_wire",
    "checked_post_init",
    "compile_builders",
    "getter",
    "slot_setter",
]

_setattr = object.__setattr__
_new = object.__new__


def checked_post_init(self: Any) -> None:
    """Reference validation: every field's Field.check in order; the first bad one raises."""
    owner = type(self).__name__
    for name, check in self._CHECKS:
        _setattr(self, name, check(owner, getattr(self, name)))


def checked_from_wire(cls: Any, items: Sequence[Any]) -> Any:
    """Reference ``from_wire``: a new ``cls`` body from decoded ``items``, each field checked."""
    self: Any = _new(cls)
    owner = cls.__name__
    for (name, check), value in zip(cls._CHECKS, items, strict=True):
        _setattr(self, name, check(owner, value))
    return self


def slot_setter(cls: type, name: str) -> Callable[[Any, Any], None]:
    """The ``__set__`` of slot ``name`` of ``cls`` or a base: stores past the frozen check."""
    owner = next(k for k in cls.__mro__ if name in k.__dict__)
    setter: Callable[[Any, Any], None] = owner.__dict__[name].__set__
    return setter


def getter(names: tuple[str, ...]) -> Callable[[Any], tuple[Any, ...]]:
    """A function returning the attributes ``names`` of its argument as a tuple."""
    # attrgetter runs in C; it returns a bare value for one name, so wrap that case.
    if not names:
        return lambda _self: ()
    get = attrgetter(*names)
    if len(names) == 1:
        return lambda self: (get(self),)
    return get


def compile_builders(
    cls: type, fields: tuple[Field, ...]
) -> tuple[Callable[[Sequence[Any]], Any], Callable[[Any], None]]:
    """Generate ``from_wire(items)`` and ``__post_init__(self)`` for ``cls`` from ``fields``.

    Why generated (as dataclasses generates ``__init__``): the reference paths
    above make two calls per field plus a loop, several µs per body and most of
    a decode. The generated functions run every field's
    :meth:`~firmware_proto.fields.Field.inline` test in one frame and round all
    float fields to binary32 with one ``struct`` call. On the first value a test
    does not accept they hand the *original* input to the reference path, so
    the errors raised (and their wording) are exactly the reference ones. The
    source is registered with linecache, so tracebacks and debuggers show it.
    """
    names = tuple(f.name for f in fields)
    local = [f"v{i}" for i in range(len(names))]
    ns: dict[str, Any] = {
        "cls": cls,
        "owner": cls.__name__,
        "new": _new,
        "checked_from_wire": checked_from_wire,
        "checked_post_init": checked_post_init,
    }
    # Storing through the slot descriptors' __set__ skips the attribute lookup
    # object.__setattr__ does by name (and, like it, the frozen __setattr__).
    ns.update({f"{v}_set": slot_setter(cls, n) for v, n in zip(local, names, strict=True)})

    def checks(reject: str) -> tuple[list[Inline], list[str]]:
        inl = [f.inline(v, ns, reject) for f, v in zip(fields, local, strict=True)]
        lines = [line for i in inl for line in i.lines]
        floats = [x for i in inl for x in i.floats]
        if floats:
            ns["f32s"] = struct.Struct(f"<{len(floats)}f")
            lines.append(f"{', '.join(floats)}, = f32s.unpack(f32s.pack({', '.join(floats)}))")
        return inl, lines

    inl, lines = checks("return checked_from_wire(cls, items)")
    src = ["def from_wire(items):"]
    if names:
        src.append(f"    {', '.join(local)}, = items")
    src += [f"    {line}" for line in lines]
    src.append("    self = new(cls)")
    src += [f"    {v}_set(self, {i.value})" for v, i in zip(local, inl, strict=True)]
    src.append("    return self")

    inl, lines = checks("return checked_post_init(self)")
    src.append("def post_init(self):")
    src += [f"    {v} = self.{n}" for v, n in zip(local, names, strict=True)]
    src += [f"    {line}" for line in lines]
    src += [f"    {v}_set(self, {i.value})" for v, i in zip(local, inl, strict=True) if not i.same]
    src.append("    return None")

    text = "\n".join(src) + "\n"
    filename = f"<firmware_proto builders {cls.__name__}>"
    linecache.cache[filename] = (len(text), None, text.splitlines(True), filename)
    exec(compile(text, filename, "exec"), ns)  # source built from our own catalogue only
    return ns["from_wire"], ns["post_init"]
