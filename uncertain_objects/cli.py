"""The ``uncertain-objects`` console command.

Imports only go downhill (``sim_harness -> detector -> uncertain_objects``), so this
module cannot import the subcommands of ``detector`` or ``sim_harness``. Each package
registers its subcommands as entry points in the group ``uncertain_objects.commands``;
each entry point names a :class:`Command`. A command module imports only light
modules at import time and its heavy dependencies (torch, highway-env, ...) inside
``run``, so ``--help`` always works and a missing extra gives a one-line answer naming
the extra to install.

The error policy (one line and a non-zero exit for every expected failure, tracebacks
only with ``--debug``, a clean Ctrl-C) and the checks commands run before working are in
:mod:`uncertain_objects.cli_errors`.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata

from uncertain_objects.cli_errors import CommandError, describe_os_error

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
    examples : command lines shown under "examples" in the subcommand's ``--help``.
    on_interrupt : what to say after Ctrl-C (how to continue), or None.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int | None]
    extra: str | None = None
    examples: tuple[str, ...] = ()
    on_interrupt: str | None = None


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Shows each option's default after its help line (unless the help already names
    it); keeps the examples in the epilog as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or action.default in (None, False, argparse.SUPPRESS):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            default = action.default
            if isinstance(default, (list, tuple)):
                default = " ".join(str(v) for v in default)
            return f"{text} (default: {str(default).replace('%', '%%')})"
        return text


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


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line (not the whole usage): the option,
    the value, what is wrong, and where the help is."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser(commands: dict[str, Command]) -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="uncertain-objects",
        description="Uncertain lidar objects: confidence hulls, detector, closed-loop harness.")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of a failure instead of one line")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    for cmd in commands.values():
        epilog = None
        if cmd.examples:
            epilog = "examples:\n" + "\n".join(f"  {e}" for e in cmd.examples)
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help, epilog=epilog,
                           formatter_class=HelpFormatter)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show the full traceback of a failure instead of one line")
        cmd.add_arguments(p)
        p.set_defaults(_command=cmd)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    commands = discover_commands()
    parser = build_parser(commands)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a bad option (its one line is printed)
        return 0 if exc.code is None else int(exc.code)
    level = logging.WARNING - 10 * min(args.verbose + 1, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    cmd: Command | None = getattr(args, "_command", None)
    if cmd is None:
        parser.print_help()
        return 0
    try:
        code = cmd.run(args)
    except ModuleNotFoundError as exc:
        if args.debug:
            raise
        print(_missing_extra_message(cmd, exc), file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        if args.debug:
            raise
        hint = f": {cmd.on_interrupt}" if cmd.on_interrupt else ""
        print(f"\nuncertain-objects {cmd.name}: interrupted{hint}", file=sys.stderr)
        return 130
    except (CommandError, ValueError, OSError) as exc:
        if args.debug:
            raise
        text = describe_os_error(exc) if isinstance(exc, OSError) else str(exc)
        text = " ".join(text.split())  # one line, whatever the message held
        print(f"uncertain-objects {cmd.name}: error: {text}", file=sys.stderr)
        return 2
    return 0 if code is None else int(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
