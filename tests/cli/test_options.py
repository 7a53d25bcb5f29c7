"""What the command modules share: the groups' options and the skill levels read from the protocol."""

from __future__ import annotations

import typer
from typer.core import TyperOption

from hcsf.cli.app import app
from hcsf.cli.options import GroupOption, levels_text, skill_levels, synthetic_level


def test_the_groups_options_are_new_group_options_declared_as_typer_declared_them():
    command = typer.main.get_command(app)
    ctx = typer.Context(command)
    options = {p.name: p for p in command.params}
    assert set(options) == {"database_url", "protocol_dir", "operator"}
    assert all(type(p) is GroupOption for p in options.values())
    assert options["database_url"].opts == ["--db"]
    assert options["database_url"].envvar == "HCSF_DATABASE_URL"
    assert options["protocol_dir"].metavar == "<path>"
    help_option = command.get_help_option(ctx)
    assert type(help_option) is GroupOption and help_option is command.get_help_option(ctx)
    add = command.get_command(ctx, "participant").get_command(ctx, "add")
    assert {type(p) for p in add.params if p.name == "skill"} == {TyperOption}  # a command's own


def test_a_group_option_hands_on_a_text_or_nothing_as_it_is():
    option = typer.main.get_command(app).params[0]
    ctx = typer.Context(typer.main.get_command(app))
    assert option.process_value(ctx, "sqlite:///x.sqlite") == "sqlite:///x.sqlite"
    assert option.process_value(ctx, None) is None


def test_the_skill_levels_come_from_the_protocols_scale(protocol):
    assert (
        skill_levels(protocol)
        == [lv.level for lv in protocol.skill_scale.levels]
        == [1, 2, 3, 4, 5]
    )
    assert levels_text(skill_levels(protocol)) == "1-5"


def test_a_synthetic_driver_names_a_level_of_the_scale():
    assert synthetic_level("synthetic:3", [1, 2, 3]) == 3
    assert synthetic_level("synthetic:4", [1, 2, 3]) is None
    assert synthetic_level("synthetic:x", [1, 2, 3]) is None
    assert synthetic_level("person:3", [1, 2, 3]) is None
