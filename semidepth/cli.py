"""``semidepth`` command line (train / evaluate / predict arrive with their issues)."""

from __future__ import annotations

import argparse
import sys

from semidepth import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="semidepth", description="Semi-supervised monocular depth (SemiDepth) in PyTorch.")
    parser.add_argument("--version", action="version", version=f"semidepth {__version__}")
    return parser


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print("semidepth: no subcommand yet; `kittiprep synth` prepares data for it.", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
