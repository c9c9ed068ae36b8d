"""``python -m pipelines {demo,kitti,ablation} [options]``."""

from __future__ import annotations

import importlib
import sys

PIPELINES = ("demo", "kitti", "ablation")


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1] not in PIPELINES:
        print(f"usage: python -m pipelines {{{','.join(PIPELINES)}}} [options]  (--help after the name for its options)", file=sys.stderr)
        return 2
    return importlib.import_module(f"pipelines.{sys.argv[1]}").main(sys.argv[2:])


if __name__ == "__main__":
    sys.exit(main())
