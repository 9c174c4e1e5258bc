"""Help that teaches: every option of every subcommand has a help line and shows its
default, and every subcommand's help ends with examples."""

from __future__ import annotations

import argparse

import pytest

from uncertain_objects import cli

COMMANDS = cli.discover_commands()


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser(COMMANDS)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_has_help_and_its_default(name):
    p = _subparsers()[name]
    text = p.format_help()
    for action in p._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        label = action.option_strings[0] if action.option_strings else action.dest
        assert action.help and action.help.strip(), f"{name} {label}: no help text"
        shown = p._get_formatter()._get_help_string(action)
        if action.default not in (None, False, argparse.SUPPRESS):
            assert "default" in shown.lower(), f"{name} {label}: default not shown"
    assert "examples:\n  uncertain-objects " + name.split()[0] in text, f"{name}: no examples"


def test_defaults_are_shown_once_and_exactly():
    text = _subparsers()["train"].format_help()
    flat = " ".join(text.split())
    assert "passes over the train split (default: 20)" in flat
    assert "frames per step (default: 2)" in flat
    sim = " ".join(_subparsers()["sim"].format_help().split())
    assert "(default: sim_out)" in sim and "(default: 1)" in sim  # --out, --workers
    assert "episode length [s] (default: 30.0)" in sim
    demo = " ".join(_subparsers()["hull-demo"].format_help().split())
    assert demo.count("default") == demo.count("(default: ")  # never "(default 0.95) (default..."


def test_examples_name_real_options():
    """Every option an example uses exists on its subcommand (examples cannot drift)."""
    subs = _subparsers()
    for name, cmd in COMMANDS.items():
        known = {s for a in subs[name]._actions for s in a.option_strings}
        for example in cmd.examples:
            for word in example.split("#")[0].split():
                if word.startswith("--"):
                    assert word in known, f"{name} example uses unknown {word}: {example}"


def test_progress_bars_say_what_they_count():
    from sim_harness.sweep import _bar

    with _bar(3, progress=True) as bar:
        assert bar.desc == "episodes, all settings and peers" and bar.unit == "episode"
