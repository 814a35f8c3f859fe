"""What a setting's value must be, checked wherever the value comes from (flags, a session or
--config file, code), and said the same way everywhere.

A settings dataclass gives each field its rule in the field's metadata
(`max_gap_s: float = field(default=0.2, metadata=number(at_least=0))`) and calls
`check_fields(self, "settings.clean")` in __post_init__; the session file's own keys use the
same rules (config.schema). Numbers are finite: `nan` and `inf` (which TOML spells) are
refused, and so is a bool where a number goes (TOML's true is not 1).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from roofing_pipeline.errors import ConfigError

RULE = "rule"  # the metadata key of a field's rule


@dataclass(frozen=True)
class Rule:
    """kind: "number" (int or float), "whole" (int), "flag" (bool) or "choice" (one of
    `choices`); at_least / above / at_most bound numbers; optional: None
    (unset) is allowed too."""

    kind: str
    at_least: float | None = None
    above: float | None = None
    at_most: float | None = None
    choices: tuple[str, ...] = ()
    optional: bool = False

    def describe(self) -> str:
        """What the value must be, as the error says it ("a number >= 0")."""
        what = {
            "number": "a number",
            "whole": "a whole number",
            "flag": "true or false",
            "choice": " or ".join(repr(c) for c in self.choices),
        }[self.kind]
        bounds = [f">= {self.at_least:g}"] if self.at_least is not None else []
        bounds += [f"> {self.above:g}"] if self.above is not None else []
        bounds += [f"<= {self.at_most:g}"] if self.at_most is not None else []
        return f"{what} {' and '.join(bounds)}".strip()

    def problem(self, value: Any) -> str | None:
        """None when `value` follows the rule, else "must be ..., got ..."."""
        if value is None and self.optional:
            return None
        if not self._kind_fits(value) or not self._in_bounds(value):
            return f"must be {self.describe()}, got {value!r}"
        return None

    def _kind_fits(self, value: Any) -> bool:
        if self.kind == "flag":
            return isinstance(value, bool)
        if isinstance(value, bool):
            return False
        if self.kind == "number":
            return isinstance(value, int | float) and math.isfinite(value)
        if self.kind == "whole":
            return isinstance(value, int)
        return self.kind == "choice" and value in self.choices

    def _in_bounds(self, value: Any) -> bool:
        if self.kind not in ("number", "whole"):
            return True
        return (
            (self.at_least is None or value >= self.at_least)
            and (self.above is None or value > self.above)
            and (self.at_most is None or value <= self.at_most)
        )


def number(*, at_least=None, above=None, at_most=None, optional=False) -> dict:
    """Field metadata: a finite number within the bounds."""
    return {RULE: Rule("number", at_least, above, at_most, optional=optional)}


def whole(*, at_least=None, at_most=None) -> dict:
    """Field metadata: a whole number within the bounds."""
    return {RULE: Rule("whole", at_least, None, at_most)}


def flag() -> dict:
    """Field metadata: true or false."""
    return {RULE: Rule("flag")}


def rule_of(field: dataclasses.Field) -> Rule:
    """The rule of a settings field (every settings field has one: tests/test_rules.py)."""
    return field.metadata[RULE]


def check_fields(settings, where: str) -> None:
    """ConfigError naming `where`.<field> for the first field whose value breaks its rule."""
    for field in dataclasses.fields(settings):
        if RULE in field.metadata:
            problem = rule_of(field).problem(getattr(settings, field.name))
            if problem:
                raise ConfigError(f"{where}.{field.name} {problem}")
