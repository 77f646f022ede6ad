"""The ``sonofem`` command line.

User errors (bad scene, bad option) print one line on stderr and exit with status 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from phantoms import SceneError, load_scene

EXIT_USAGE = 2


def _cmd_validate(args) -> int:
    from phantoms.summary import summary

    scene = load_scene(args.scene)
    print(summary(scene))
    print("scene is valid")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all sub-commands."""
    parser = argparse.ArgumentParser(prog="sonofem", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("validate", help="check a scene file and print a summary")
    p.add_argument("scene", help="scene JSON file")
    p.set_defaults(func=_cmd_validate)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"sonofem: warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    """Entry point of the ``sonofem`` console script."""
    args = build_parser().parse_args(argv)
    warnings.showwarning = _show_warning
    try:
        return args.func(args)
    except SceneError as exc:
        print(f"sonofem: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("sonofem: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
