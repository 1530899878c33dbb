"""The CLI's option machinery: every option of `vpr` is a `VprOption`, made by `option(...)`
or generated from a settings dataclass by `settings_options(...)`.

- A `VprOption` that is not repeatable (`multiple=False`) refuses a second occurrence:
  `Error: --radius given twice (5, then 6); it takes one value`, exit status 1. The parser
  collects each occurrence (an `append` action instead of `store`), and `consume_value`
  refuses more than one before any value is converted. Eager options (--help, --version)
  stop at their first occurrence and are left alone.
- `settings_options(SomeSettings)` turns each field of a settings dataclass
  (vpr_analytics/settings/) into an option, with the field's flag, default, help and
  type, and hands the command one validated settings object; a default is never written
  in the CLI.
- `dataset_option(multiple=...)`: -d/--dataset, one dataset or (repeatable) several.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import click

from ..errors import VprError
from ..settings.base import Settings, Spec


class VprOption(click.Option):
    """A click option that refuses to be given twice unless it is `multiple` (see the module doc)."""

    setting: Spec | None = None  # the declaration it was generated from (settings_options)

    def __init__(self, *args: Any, setting: Spec | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.setting = setting

    @property
    def collects(self) -> bool:
        """True when the parser collects every occurrence for `consume_value` to check."""
        return not (self.multiple or self.count or self.is_eager)

    def add_to_parser(self, parser: Any, ctx: click.Context) -> None:
        if not self.collects:
            super().add_to_parser(parser, ctx)
            return
        add_option = parser.add_option

        def collecting(*args: Any, **kwargs: Any) -> None:  # store -> append, store_const -> append_const
            kwargs["action"] = {"store": "append", "store_const": "append_const"}.get(kwargs["action"],
                                                                                       kwargs["action"])
            add_option(*args, **kwargs)

        parser.add_option = collecting
        try:
            super().add_to_parser(parser, ctx)
        finally:
            del parser.add_option

    def consume_value(self, ctx: click.Context, opts: Mapping[str, Any]) -> Any:
        if self.collects and self.name in opts:
            given = opts[self.name]
            if len(given) > 1 and not ctx.resilient_parsing:
                raise VprError(f"{self.display_name} given {_times(len(given))} ({self._shown(given)}); "
                               "it takes one value")
            opts = {**opts, self.name: given[-1]}
        return super().consume_value(ctx, opts)

    @property
    def display_name(self) -> str:
        names = [*self.opts, *self.secondary_opts]
        longs = [n for n in names if n.startswith("--")]
        if self.is_bool_flag and self.secondary_opts:
            return "/".join(longs or names)
        return max(longs or names, key=len) if longs else names[0]

    def _shown(self, given: Sequence[Any]) -> str:
        def one(value: Any) -> str:
            if self.is_flag:
                if self.is_bool_flag and self.secondary_opts:
                    return _long(self.opts) if value else _long(self.secondary_opts)
                return _long(self.opts)
            return " ".join(map(str, value)) if isinstance(value, tuple | list) else str(value)

        shown = [one(v) for v in given]
        return ", then ".join([", ".join(shown[:-1]), shown[-1]]) if len(shown) > 2 else ", then ".join(shown)


def _long(opts: Sequence[str]) -> str:
    longs = [o for o in opts if o.startswith("--")]
    return longs[0] if longs else opts[0]


def _times(n: int) -> str:
    return "twice" if n == 2 else f"{n} times"


def option(*param_decls: str, **attrs: Any) -> Callable[[Any], Any]:
    """`click.option` making a VprOption: every option of the CLI is made here or by `settings_options`."""
    attrs.setdefault("cls", VprOption)
    return click.option(*param_decls, **attrs)


def _click_type(spec: Spec, override: Any) -> Any:
    if override is not None:
        return override
    if spec.choices is not None:
        return click.Choice(spec.choices)
    if spec.kind is Path:
        return click.Path(path_type=Path)
    return spec.kind


def setting_option(dest: str, spec: Spec, default: Any, *, click_type: Any = None) -> Callable[[Any], Any]:
    """The click option of one declared setting, its value passed as keyword `dest`."""
    decls = [spec.flag, *([spec.short] if spec.short else []), dest]
    kwargs: dict[str, Any] = {"help": spec.help, "setting": spec}
    if spec.kind is bool:
        if spec.secondary:
            decls[0] = f"{spec.flag}/{spec.secondary}"
        kwargs.update(is_flag=True, default=bool(default), show_default=bool(spec.secondary))
    else:
        kwargs.update(type=_click_type(spec, click_type), default=default, show_default=default is not None)
        if spec.metavar:
            kwargs["metavar"] = spec.metavar
    return option(*decls, **kwargs)


def settings_options(cls: type[Settings], *, into: str | None = "settings", only: Sequence[str] | None = None,
                     types: Mapping[str, Any] | None = None,
                     check: Callable[[Any], None] | None = None) -> Callable[[Any], Any]:
    """Decorate a command with one option per setting of `cls` (or those named in `only`).

    The command receives one `cls` object, validated, as keyword `into` (with `into=None`,
    each setting as its own keyword instead). `types` overrides a setting's click type (e.g.
    a parameter type with its own message); `check` runs after validation (combinations)."""
    specs = cls.specs()
    defaults = cls.defaults()
    names = list(only) if only is not None else list(specs)

    prefix = f"{into or 'setting'}__"  # the options' keywords: unique beside the command's own options

    def decorate(f: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(f)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            values = {n: kwargs.pop(prefix + n) for n in names}
            built = cls(**values) if only is None else None
            if built is not None:
                built.validate()
                if check is not None:
                    check(built)
            else:
                for n in names:
                    specs[n].check(values[n])
            if into is None:
                return f(*args, **values, **kwargs)
            return f(*args, **{into: built if built is not None else values}, **kwargs)

        g: Callable[..., Any] = wrapper
        for n in reversed(names):
            g = setting_option(prefix + n, specs[n], defaults[n], click_type=(types or {}).get(n))(g)
        return g

    return decorate


def dataset_option(*, multiple: bool = False, required: bool = True, help: str | None = None) -> Callable[[Any], Any]:  # noqa: A002
    """-d/--dataset: one dataset id (as `dataset`) or, with `multiple`, several (as `datasets`)."""
    if multiple:
        return option("--dataset", "-d", "datasets", multiple=True, required=required,
                      help=help or "Dataset id (as listed by `vpr datasets`); repeat for several.")
    return option("--dataset", "-d", "dataset", required=required,
                  help=help or "Dataset id (as listed by `vpr datasets`).")


def save_option(help: str = "Also write the result table to the lake.") -> Callable[[Any], Any]:  # noqa: A002
    """--save/--no-save: whether a command writes its results to the lake (it does by default)."""
    return option("--save/--no-save", default=True, show_default=True, help=help)


def technique_option(*, help: str = "Only these techniques (repeat or comma-separate; default: all of the dataset).",  # noqa: A002
                     dest: str = "techniques", flags: Sequence[str] = ("--technique", "-t")) -> Callable[[Any], Any]:
    """-t/--technique, repeatable and comma-separable."""
    return option(*flags, dest, multiple=True, help=help)
