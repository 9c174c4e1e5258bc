"""The console command: every registered subcommand loads, and missing extras are named."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from uncertain_objects import cli

EXPECTED = {"hull-demo", "synth", "gridmap", "evaluate-ap", "train", "detect", "sim", "calibrate",
            "evaluate"}


def test_every_registered_command_loads():
    commands = cli.discover_commands()
    assert EXPECTED <= set(commands)
    for name, cmd in commands.items():
        assert isinstance(cmd, cli.Command), name
        assert cmd.help != "(unavailable: a dependency is missing)", name


def test_help_of_each_subcommand_builds():
    parser = cli.build_parser(cli.discover_commands())
    for name in EXPECTED:
        with pytest.raises(SystemExit) as exc:
            parser.parse_args([name, "--help"])
        assert exc.value.code == 0


def test_missing_extra_is_named(monkeypatch, capsys):
    def run(_args):
        raise ModuleNotFoundError("No module named 'torch'", name="torch")

    fake = cli.Command(name="fake", help="x", add_arguments=lambda p: None, run=run)
    monkeypatch.setattr(cli, "discover_commands", lambda: {"fake": fake})
    assert cli.main(["fake"]) == 3
    err = capsys.readouterr().err
    assert "'detector' extra" in err and "uncertain-objects[detector]" in err


def test_user_errors_exit_2_without_traceback(monkeypatch, capsys):
    def run(_args: argparse.Namespace):
        raise ValueError("p must lie in (0, 1), got 1.5")

    fake = cli.Command(name="fake", help="x", add_arguments=lambda p: None, run=run)
    monkeypatch.setattr(cli, "discover_commands", lambda: {"fake": fake})
    assert cli.main(["fake"]) == 2
    err = capsys.readouterr().err
    assert "p must lie in (0, 1)" in err and "Traceback" not in err


def test_module_entry_point_runs():
    out = subprocess.run([sys.executable, "-m", "uncertain_objects", "--help"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    assert "hull-demo" in out.stdout


def test_parse_errors_are_one_line_and_main_returns_their_code(capsys):
    assert cli.main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice: 'no-such-command'" in err
    assert "(see 'uncertain-objects --help')" in err
    assert cli.main(["--help"]) == 0
    assert "--debug" in capsys.readouterr().out


def test_errors_with_newlines_still_print_one_line(monkeypatch, capsys):
    def run(_args):
        raise ValueError("first line\nsecond line")

    fake = cli.Command(name="fake", help="x", add_arguments=lambda p: None, run=run)
    monkeypatch.setattr(cli, "discover_commands", lambda: {"fake": fake})
    assert cli.main(["fake"]) == 2
    assert capsys.readouterr().err == "uncertain-objects fake: error: first line second line\n"
