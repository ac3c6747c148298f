"""What a conformance case is: an async function of an :class:`Endpoint`, its spec clause, a bound.

A case is a plain ``async def name(endpoint) -> None`` registered with :func:`case`.
It passes by returning, fails by raising :class:`CaseFailed` (use :func:`require`,
which states the clause, what was expected and what arrived), and skips by
raising :class:`CaseSkipped`. Both runners — the pytest plugin and
``tilenet conformance`` — call the same function through
:func:`firmware_proto.conformance.runner.run_case`, which applies the time bound
(``asyncio.timeout`` at the call site) and restores the endpoint afterwards.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    from firmware_proto.conformance.endpoint import Endpoint

__all__ = [
    "CASES",
    "Case",
    "CaseFailed",
    "CaseFunc",
    "CaseSkipped",
    "case",
    "require",
    "require_close",
]

CaseFunc = Callable[["Endpoint"], Awaitable[None]]
F = TypeVar("F", bound=CaseFunc)


class CaseFailed(AssertionError):
    """The endpoint broke a rule: ``clause`` cites the spec, ``expected`` vs ``got``."""

    def __init__(self, clause: str, what: str, *, expected: object, got: object) -> None:
        self.clause = clause
        self.what = what
        self.expected = expected
        self.got = got
        super().__init__(f"{clause}: {what}: expected {expected}, got {got}")


class CaseSkipped(Exception):
    """The case does not apply to this endpoint (``reason`` says why)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


@dataclass(frozen=True, slots=True)
class Case:
    """One conformance case.

    ``id`` is dotted (``group.name``), ``clause`` cites docs/protocol.md (e.g. ``§5.3``),
    ``title`` is the rule in words, ``budget_s`` the time bound in seconds (loop
    time: virtual under a ``sim://`` endpoint), ``multi_tile`` skips it on a 1×1.
    """

    id: str
    clause: str
    title: str
    func: CaseFunc
    budget_s: float
    multi_tile: bool = False

    @property
    def group(self) -> str:
        return self.id.split(".", 1)[0]

    async def __call__(self, endpoint: Endpoint) -> None:
        await self.func(endpoint)


#: Every registered case, in definition order (the order both runners use).
CASES: list[Case] = []


def case(
    id: str, *, clause: str, title: str, budget_s: float = 10.0, multi_tile: bool = False
) -> Callable[[F], F]:
    """Register the decorated ``async def f(endpoint)`` as a case; returns it unchanged."""

    def deco(func: F) -> F:
        if any(c.id == id for c in CASES):
            raise RuntimeError(f"conformance case {id!r} registered twice")
        CASES.append(Case(id, clause, title, func, budget_s, multi_tile))
        return func

    return deco


def require(condition: bool, clause: str, what: str, *, expected: object, got: object) -> None:
    """Raise :class:`CaseFailed` unless ``condition``."""
    if not condition:
        raise CaseFailed(clause, what, expected=expected, got=got)


def require_close(
    value: float, target: float, tolerance: float, clause: str, what: str, *, unit: str = ""
) -> None:
    """Require ``|value − target| ≤ tolerance`` (same unit for all three)."""
    u = f" {unit}" if unit else ""
    require(
        abs(value - target) <= tolerance,
        clause,
        what,
        expected=f"{target:.6g}{u} ± {tolerance:.3g}{u}",
        got=f"{value:.6g}{u}",
    )
