"""The value every named check returns."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

__all__ = ["CheckResult"]


@dataclass(frozen=True)
class CheckResult:
    """A named verdict with the figures it rests on (plain values, for JSON)."""

    name: str
    passed: bool
    detail: str
    figures: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "figures", dict(self.figures))  # a copy: the caller's dict may change

