"""Command line: ``python -m fmu build [--out DIR]`` | ``python -m fmu table``."""

import argparse
import sys

from . import builder


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    build = commands.add_parser("build", help="build Quadrotor.fmu")
    build.add_argument("--out", default="build",
                       help="output directory (default: build, relative to the current directory)")
    commands.add_parser("table", help="print the variable table as Markdown")
    args = parser.parse_args(argv)

    if args.command == "build":
        try:
            print(builder.build_fmu(args.out))
        except builder.BuildError as exc:
            print(f"python -m fmu build: {exc}", file=sys.stderr)
            return 2
    else:
        sys.stdout.write(builder.markdown_table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
