"""The `seeknet` dispatcher: every subcommand resolves, and user errors exit 2 with a message."""

import argparse
import errno
import importlib
import os
from pathlib import Path

import pytest

from seeknet_ros import cli

ROOT = Path(__file__).resolve().parents[2]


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


def _random_file(path):
    path.write_bytes(bytes(range(256)) * 16)  # not UTF-8: no YAML or JSON reader takes it
    return path


def test_bad_values_and_files_exit_2_with_one_line_and_no_traceback(tmp_path, capsys):
    random_yaml = _random_file(tmp_path / "random.yaml")
    random_json = _random_file(tmp_path / "random.json")
    dataset = tmp_path / "data"
    dataset.mkdir()
    _random_file(dataset / "meta.json")
    nowhere = tmp_path / "no" / "such" / "folder" / "out.json"
    rowless = tmp_path / "rowless.json"
    rowless.write_text('{"meta": {"episodes": {"Passive": [{"a": 1}]}}}')
    flat = tmp_path / "flat.yaml"  # TrainConfig keys without their train: section
    flat.write_text("total_steps: 10\n")
    cases = [
        (["sim", "--config", str(random_yaml)], "not a text (YAML) file"),
        (["sim", "--config", str(tmp_path)], "is a directory"),
        (["sim", "--config", str(ROOT / "config" / "sim.yaml")], "a ROS parameter file"),
        (
            ["eval-policy", "--merge", str(random_json), "--out", str(tmp_path / "m.json")],
            "not a JSON file (an eval-policy results file)",
        ),
        (["eval-policy", "--out", str(nowhere)], "does not exist"),
        (
            ["eval-policy", "--merge", str(rowless), "--out", str(tmp_path / "m.json")],
            "each with its family and seed",
        ),
        (["eval-perception", "--data", str(dataset)], "not a JSON file"),
        (["compute-priors", "--data", str(dataset), "--out", str(nowhere)], "does not exist"),
        (["eval", "--report", "--no-docs", "--out", str(tmp_path)], "contradicts"),
        (
            ["train-policy", "--config", str(flat), "--out", str(tmp_path / "run")],
            "expected one top-level key, train",
        ),
    ]
    for argv, message in cases:
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith(f"seeknet {argv[0]}: error: ") and message in err, (argv, err)
        assert "Traceback" not in err and err.count("\n") == 1, err


def test_a_path_the_command_cannot_write_is_a_message_not_a_traceback(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code = cli.main(["sim", "--steps", "1", "--no-gif", "--out", str(blocker / "pictures")])
    err = capsys.readouterr().err
    assert code == 2 and err == f"seeknet sim: error: {blocker / 'pictures'}: not a directory\n"
    denied = PermissionError(errno.EACCES, os.strerror(errno.EACCES), "/x/y")
    assert cli.error_message(denied) == "/x/y: permission denied"
    assert cli.error_message(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))) == (
        "no space left on device"
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["sim", "--seed", "-1"], "--seed: must be >= 0"),
        (["eval-perception", "--data", "d", "--score-threshold", "2"], "must be in [0, 1]"),
        (["eval-policy", "--network-steps", "-5"], "must be >= 0"),
        (["compute-priors", "--data", "d", "--out", "p.json", "--k", "0"], "must be >= 1"),
        (["demo", "--wall-timeout", "-1"], "must be a finite number > 0"),
        (["eval-tracking", "sim", "--min-visible", "nan"], "must be in [0, 1]"),
    ],
)
def test_out_of_range_flags_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err
