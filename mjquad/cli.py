"""The `mjquad` command.

Each area of the package contributes its subcommands from a `commands.py` module with a
`register(subparsers)` function, so this file only assembles them.
"""

import argparse
import importlib
import sys

# Modules that contribute subcommands, in the order they appear in --help.
COMMAND_MODULES = (
    "mjquad.quad.commands",
    "mjquad.scene.commands",
    "mjquad.track.commands",
    "mjquad.commands",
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


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
