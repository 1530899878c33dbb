"""One definition per setting: a dataclass field declares its default, its flag, its help and its checks.

An analysis's settings are a frozen dataclass deriving from `Settings` whose fields are made
by `setting(...)` (a new setting) or `like(Other, "name", ...)` (an existing one, re-used
with another default, flag or help: the evidence table's optional folds, SwitchFuse's
--unit-order). `validate()` checks every field against its declaration and raises VprError
naming the flag; the CLI generates its click options from the same declarations
(vpr_analytics/cli/options.py `settings_options`), so a default, a flag or a range is
written once, here, and nowhere else.

Only the standard library is imported: `vpr --help`, `vpr sql` and `vpr datasets` stay light.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from ..errors import VprError

SPEC = "vpr_setting"  # the key of a field's metadata that holds its Spec
KINDS = (int, float, str, bool, Path)


@dataclass(frozen=True)
class Spec:
    """How one setting is given and checked.

    kind: int, float, str, bool (a flag) or Path; choices: the allowed strings; low / high:
    inclusive bounds; optional: None is allowed (the default is None); finite: a float must
    be finite; short: a one-letter alias such as "-k"; flag: the long option ("--top-k");
    metavar: how the help names the value.
    """

    help: str
    kind: type
    flag: str
    choices: tuple[str, ...] | None = None
    low: float | None = None
    high: float | None = None
    optional: bool = False
    finite: bool = True
    short: str | None = None
    metavar: str | None = None
    secondary: str | None = None  # a flag's "off" spelling, e.g. --no-save
    meaning: str | None = None  # what the number counts, named in a range error ("at least 1 (...)")

    def check(self, value: Any) -> None:
        """Raise VprError when `value` is not a valid value of this setting."""
        if value is None:
            if self.optional:
                return
            raise VprError(f"{self.flag} needs a value")
        if self.kind is bool:
            if not isinstance(value, bool):
                raise VprError(f"{self.flag} must be true or false, got {value!r}")
        elif self.kind is int:
            if isinstance(value, bool) or not _is_int(value):
                raise VprError(f"{self.flag} must be a whole number{self._range()}, got {value!r}")
            self._check_range(value, "a whole number")
        elif self.kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float) or _is_nan(value) \
                    or (self.finite and not math.isfinite(value)):
                raise VprError(f"{self.flag} must be a finite number{self._range()}, got {value!r}")
            self._check_range(value, "a finite number")
        elif self.kind is str:
            if not isinstance(value, str):
                raise VprError(f"{self.flag} must be text, got {value!r}")
            if self.choices is not None and value not in self.choices:
                raise VprError(f"{self.flag} must be one of {', '.join(self.choices)}, got {value!r}")
        elif self.kind is Path and not isinstance(value, str | Path):
            raise VprError(f"{self.flag} must be a path, got {value!r}")

    def _range(self) -> str:
        if self.low is not None and self.high is not None:
            return f" in [{_num(self.low)}, {_num(self.high)}]"
        if self.low is not None:
            return f" >= {_num(self.low)}"
        if self.high is not None:
            return f" <= {_num(self.high)}"
        return ""

    def _check_range(self, value: float, what: str) -> None:
        if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
            if self.low is not None and self.high is not None:
                raise VprError(f"{self.flag} must be in [{_num(self.low)}, {_num(self.high)}], got {value!r}")
            if self.kind is int and self.low is not None:
                what = f" ({self.meaning})" if self.meaning else ""
                raise VprError(f"{self.flag} must be at least {_num(self.low)}{what}, got {value!r}")
            raise VprError(f"{self.flag} must be {what}{self._range()}, got {value!r}")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) or type(value).__name__ in ("int32", "int64", "int16", "int8", "uint32", "uint64")


def _is_nan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def setting(default: Any, help: str, *, kind: type | None = None, flag: str | None = None,  # noqa: A002
            choices: tuple[str, ...] | None = None, low: float | None = None, high: float | None = None,
            finite: bool = True, short: str | None = None, metavar: str | None = None,
            secondary: str | None = None, meaning: str | None = None) -> Any:
    """A dataclass field declaring one setting: its default (None makes it optional), help and checks.

    `flag` defaults to the field name with dashes (`top_k` -> `--top-k`; set when the field
    is defined, see `Settings.__init_subclass__`); `kind` defaults to the default's type
    (give it when the default is None)."""
    if kind is None:
        if default is None:
            raise TypeError("setting(None, ...) needs kind=")
        kind = type(default)
    if kind not in KINDS:
        raise TypeError(f"a setting is one of {KINDS}, not {kind}")
    spec = Spec(help=help, kind=kind, flag=flag or "", choices=choices, low=low, high=high, optional=default is None,
                finite=finite, short=short, metavar=metavar, secondary=secondary, meaning=meaning)
    return dataclasses.field(default=default, metadata={SPEC: spec})


def like(owner: type[Settings], name: str, *, default: Any = dataclasses.MISSING, **changes: Any) -> Any:
    """The setting `owner.name` re-used: the same declaration, with `changes` (help, flag, ...)
    and, when given, another default (None makes it optional). Nothing is restated."""
    source = owner.field(name)
    spec = source.metadata[SPEC]
    if default is dataclasses.MISSING:
        default = source.default
    spec = dataclasses.replace(spec, optional=spec.optional or default is None, **changes)
    return dataclasses.field(default=default, metadata={SPEC: spec})


S = TypeVar("S", bound="Settings")


class Settings:
    """Base of every settings dataclass: declared fields, their checks, and views of them."""

    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    @classmethod
    def field(cls, name: str) -> dataclasses.Field[Any]:
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            if f.name == name:
                return f
        raise KeyError(f"{cls.__name__} has no setting {name!r}")

    @classmethod
    def specs(cls) -> dict[str, Spec]:
        """Every setting of the class (inherited ones included) by field name, in declaration order."""
        out = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            spec = f.metadata.get(SPEC)
            if spec is None:
                raise TypeError(f"{cls.__name__}.{f.name} is not declared with setting() or like()")
            out[f.name] = spec if spec.flag else dataclasses.replace(spec, flag="--" + f.name.replace("_", "-"))
        return out

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        return {f.name: f.default for f in dataclasses.fields(cls)}  # type: ignore[arg-type]

    def validate(self) -> None:
        """Raise VprError (naming the flag) for the first setting whose value is not allowed."""
        for name, spec in self.specs().items():
            spec.check(getattr(self, name))

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def part(self, cls: type[S]) -> S:
        """The settings of `cls` (a part of this class, e.g. the evidence of SwitchHit) taken from self."""
        return cls(**{f.name: getattr(self, f.name) for f in dataclasses.fields(cls)})  # type: ignore[arg-type]
