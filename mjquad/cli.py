"""The `mjquad` command.

Each area of the package contributes its subcommands from a `commands.py` module with a
`register(subparsers)` function, so this file only assembles them, and owns the one error path of
every subcommand: an error of the package (a ValueError or OSError: a bad file, field or value)
is printed as one line, `mjquad <command>: <file>: field '<f>' = <value>: <reason>`, and exits
with status 2; `--debug` (anywhere on the command line) shows the traceback instead. Warnings
(a cache file that had to be rebuilt, a policy flown on another track) are one line each too.
"""

import argparse
import importlib
import sys
import warnings

# Exit status of a refused command (argparse's own usage errors use it too).
ERROR_STATUS = 2
# What the package raises for a user's mistake: ValueError (and its subclasses TrackError,
# SDFFileError, ConfigError, CheckpointError, PolicyFormatError, UnicodeDecodeError), OSError
# (missing or unwritable files).
USER_ERRORS = (ValueError, OSError)

# Modules that contribute subcommands, in the order they appear in --help.
COMMAND_MODULES = (
    "mjquad.quad.commands",
    "mjquad.scene.commands",
    "mjquad.track.commands",
    "mjquad.commands",
    "mjquad.evaluation.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjquad",
        description="Perception-aware quadrotor flight through clutter on MuJoCo and MJX.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in COMMAND_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name == module_name:  # area without commands yet
                continue
            raise
        module.register(subparsers)
    return parser


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def run_command(name: str, func, args, debug: bool = False) -> int:
    """func(args) with the package's errors as one line on stderr (status 2) and warnings as one
    line each; with debug, errors propagate with their traceback."""

    def show_warning(message, category, filename, lineno, file=None, line=None):
        print(f"{name}: warning: {_one_line(message)}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = show_warning  # the documented hook, inside catch_warnings's scope
        try:
            return int(func(args) or 0)
        except USER_ERRORS as error:
            if debug:
                raise
            print(f"{name}: {_one_line(error)}", file=sys.stderr)
            return ERROR_STATUS


def _command_name(args) -> str:
    """"mjquad scene bake" from the parsed subcommand names."""
    words = ["mjquad", args.command]
    for attribute in ("scene_command", "track_command"):
        if getattr(args, attribute, None):
            words.append(getattr(args, attribute))
    return " ".join(words)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [word for word in argv if word != "--debug"]
    parser = build_parser()
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error (allowed anywhere on the command line)")
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return ERROR_STATUS
    return run_command(_command_name(args), args.func, args, debug=debug)


if __name__ == "__main__":
    sys.exit(main())
