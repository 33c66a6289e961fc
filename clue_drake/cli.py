"""The ``clue-drake`` command.

Each module in :mod:`clue_drake.commands` adds its own sub-command through a
``register(subparsers)`` function, so command groups live beside the code they drive.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import clue_drake.commands


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="clue-drake",
        description="CLUE zero-shot object-goal navigation on a simulated Jackal in Drake.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(clue_drake.commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"clue_drake.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, KeyError, OSError) as e:
        # Bad input: one clear line naming the file/field/value, no traceback. OSError's
        # own text names the path (a missing file, an --out under a file, no permission).
        print(f"clue-drake: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
