"""What every command module shares: the command groups' class, their options, and this run's
`AppContext`, built on first use.

click processes a group's options before its command's own, so `hcsf COMMAND --help`
processes `hcsf`'s global options too; typer (0.2x) builds a pydantic TypeAdapter for each
option before it coerces the value, and every command's help page would import pydantic
(0.3–0.4 s) only to get back the text it was given. A group's options are therefore
`GroupOption`s, made by `Group` from the declarations typer built (a new option with the same
declaration), which hand on a text or None as it is.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer
from typer.core import TyperGroup, TyperOption

if TYPE_CHECKING:
    from hcsf.context import AppContext
    from hcsf.protocol import Protocol


class GroupOption(TyperOption):
    """An option of a group (`hcsf`'s global options, all text and none required, and each
    group's --help).

    None (not given) and a text are what typer's coercion returns for them, so they are passed
    on as they are (through the option's callback, where it has one); any other value goes
    through typer.
    """

    @classmethod
    def like(cls, option: TyperOption) -> GroupOption:
        """A new GroupOption declared as typer declared ``option`` (a text option or a flag:
        no prompt, one value)."""
        return cls(
            param_decls=[option.name or "", *option.opts, *option.secondary_opts],
            type_descriptor=option.type_descriptor,
            default=option.default,
            callback=option.callback,
            metavar=option.metavar,
            expose_value=option.expose_value,
            is_eager=option.is_eager,
            envvar=option.envvar,
            show_default=option.show_default,
            is_flag=option.is_flag or None,
            allow_from_autoenv=option.allow_from_autoenv,
            help=option.help,
            hidden=option.hidden,
            show_envvar=option.show_envvar,
        )

    def process_value(self, ctx: typer.Context, value: object) -> object:
        if value is not None and not isinstance(value, str):
            return super().process_value(ctx, value)
        return value if self.callback is None else self.callback(ctx, self, value)


class Group(TyperGroup):
    """`hcsf` and its command groups (`hcsf db`, …), whose own options are `GroupOption`s."""

    def __init__(self, **attrs: object) -> None:
        params = list(attrs.get("params") or [])  # type: ignore[call-overload]
        attrs["params"] = [GroupOption.like(p) if _plain_optional(p) else p for p in params]
        super().__init__(**attrs)
        self._group_help: TyperOption | None = None

    def get_help_option(self, ctx: typer.Context) -> TyperOption | None:
        """The group's --help, a `GroupOption` (made once: click tells options apart by
        identity)."""
        if self._group_help is None:
            option = super().get_help_option(ctx)
            self._group_help = GroupOption.like(option) if _plain_optional(option) else option
        return self._group_help


def _plain_optional(param: object) -> bool:
    """A TyperOption as typer makes it (not a subclass), not required, without a prompt, of
    one value: what `GroupOption.like` declares again."""
    if type(param) is not TyperOption:
        return False
    return not (param.required or param.prompt or param.multiple or param.nargs != 1)


def command_group(help: str) -> typer.Typer:
    """A command group (``hcsf db``, ``hcsf session``, …): its commands listed by ``hcsf GROUP``."""
    return typer.Typer(cls=Group, no_args_is_help=True, help=help)


class Invocation:
    """One run of the app: its global options, and the AppContext built from them on first
    use (main() reads it back to name the database in an error).

    Built on first use because click runs the group's callback before a command's own
    options are parsed: `hcsf analyze --help` would otherwise pay for pydantic and the
    settings (about half a second) to print a page of text.
    """

    options: tuple[str | None, Path | None, str | None] = (None, None, None)
    app: AppContext | None = None

    def context(self) -> AppContext:
        """The AppContext of the global options, built the first time it is asked for."""
        if self.app is None:
            from hcsf.context import AppContext, settings_from

            self.app = AppContext(settings_from(*self.options))
        return self.app

    def close(self) -> None:
        """Release the AppContext's engine, if one was built."""
        if self.app is not None:
            self.app.close()


def app_context(ctx: typer.Context) -> AppContext:
    """The AppContext of this invocation's global options (settings read on first use)."""
    return ctx.ensure_object(Invocation).context()


def skill_levels(protocol: Protocol) -> list[int]:
    """The levels of the protocol's skill scale (skill_scale.toml), in order."""
    return [level.level for level in protocol.skill_scale.levels]


def levels_text(levels: list[int]) -> str:
    """``[1, 2, 3, 4, 5]`` → ``"1-5"``: how the messages name the scale."""
    return f"{levels[0]}-{levels[-1]}"


def synthetic_level(driver: str, levels: list[int]) -> int | None:
    """``synthetic:3`` → 3 (a level of ``levels``); anything else → None (the caller names the
    option)."""
    kind, _, level = driver.partition(":")
    known = {str(k): k for k in levels}
    return known.get(level) if kind == "synthetic" else None
