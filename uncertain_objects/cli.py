"""The ``uncertain-objects`` console command.

Imports only go downhill (``sim_harness -> detector -> uncertain_objects``), so this
module cannot import the subcommands of ``detector`` or ``sim_harness``. Each package
registers its subcommands as entry points in the group ``uncertain_objects.commands``;
each entry point names a :class:`Command`. A command module imports only light
modules at import time and its heavy dependencies (torch, highway-env, ...) inside
``run``, so ``--help`` always works and a missing extra gives a one-line answer naming
the extra to install.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata

ENTRY_POINT_GROUP = "uncertain_objects.commands"

# Top-level packages an extra brings, to name the extra when one is missing.
_EXTRA_OF_MODULE = {
    "torch": "detector",
    "matplotlib": "detector",
    "tqdm": "detector",
    "imageio": "detector",
    "highway_env": "sim",
    "gymnasium": "sim",
    "cvxpy": "sim",
    "ray": "distributed",
}


@dataclass(frozen=True)
class Command:
    """A subcommand of ``uncertain-objects``.

    Parameters
    ----------
    name : the word typed after ``uncertain-objects``.
    help : one line for ``--help``.
    add_arguments : fills the subcommand's ``argparse`` parser.
    run : does the work; returns an exit code (``None`` means 0).
    extra : the pip extra whose packages ``run`` needs, named when one is missing.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int | None]
    extra: str | None = None


class CommandError(Exception):
    """A user-facing failure: printed as one line, exit code 2, no traceback."""


def discover_commands() -> dict[str, Command]:
    """Load every registered :class:`Command`, keyed by name."""
    commands: dict[str, Command] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            cmd = ep.load()
        except ModuleNotFoundError as exc:  # a command module must import light only
            cmd = _unavailable(ep.name, exc)
        if not isinstance(cmd, Command):
            raise TypeError(f"entry point {ep.name!r} gives {type(cmd).__name__}, not Command")
        commands[cmd.name] = cmd
    return dict(sorted(commands.items()))


def _unavailable(name: str, exc: ModuleNotFoundError) -> Command:
    def run(_args: argparse.Namespace) -> int:
        raise exc

    return Command(name=name, help="(unavailable: a dependency is missing)",
                   add_arguments=lambda p: None, run=run)


def _missing_extra_message(cmd: Command, exc: ModuleNotFoundError) -> str:
    top = (exc.name or "").split(".")[0]
    extra = cmd.extra or _EXTRA_OF_MODULE.get(top)
    if extra is None:
        return f"uncertain-objects {cmd.name}: missing module {exc.name!r} ({exc})"
    return (f"uncertain-objects {cmd.name}: needs the '{extra}' extra (module {top!r} is "
            f"missing); install it with: pip install 'uncertain-objects[{extra}]'")


def build_parser(commands: dict[str, Command]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="uncertain-objects",
        description="Uncertain lidar objects: confidence hulls, detector, closed-loop harness.")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for cmd in commands.values():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(p)
        p.set_defaults(_command=cmd)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    commands = discover_commands()
    parser = build_parser(commands)
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose + 1, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    cmd: Command | None = getattr(args, "_command", None)
    if cmd is None:
        parser.print_help()
        return 0
    try:
        code = cmd.run(args)
    except ModuleNotFoundError as exc:
        print(_missing_extra_message(cmd, exc), file=sys.stderr)
        return 3
    except (CommandError, ValueError, FileNotFoundError) as exc:
        print(f"uncertain-objects {cmd.name}: error: {exc}", file=sys.stderr)
        return 2
    return 0 if code is None else int(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
