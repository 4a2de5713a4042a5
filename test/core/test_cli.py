"""The `seeknet` dispatcher: every subcommand resolves, and user errors exit 2 with a message."""

import argparse
import importlib

import pytest

from seeknet_ros import cli


@pytest.mark.parametrize("name", sorted(cli.SUBCOMMANDS))
def test_every_subcommand_module_provides_the_protocol(name):
    module = importlib.import_module(cli.SUBCOMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"seeknet {name}")
    module.add_arguments(parser)
    assert callable(module.run)
    assert parser.format_help().startswith(f"usage: seeknet {name}")


def test_the_top_level_help_lists_every_subcommand_with_its_help_as_written():
    # argparse %-formats help strings: a bare "%" once printed a dict here.
    text = " ".join(cli.build_parser().format_help().split())
    for name, (_, help_text) in cli.SUBCOMMANDS.items():
        assert f"{name} {help_text}" in text


def test_no_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([])
    assert exc.value.code == 2
    assert "COMMAND" in capsys.readouterr().err


def test_unknown_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["fly"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_user_error_exits_2_with_the_message(capsys):
    assert cli.main(["sim", "--scenario", "9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("seeknet sim: error: unknown scenario family 9")
