"""Bag tools: ``recover SRC DST`` rewrites a bag left by a killed recorder into a complete one.

    python -m contibot_sim.bag_cli recover BROKEN.mcap NEW_BAG_DIR
"""
from __future__ import annotations

import argparse
import sys

from .bag import BagError, recover


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="contibot bag tools")
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("recover", help="recover a truncated bag into a new, indexed bag")
    rec.add_argument("src")
    rec.add_argument("dst")
    args = parser.parse_args(argv)
    try:
        count = recover(args.src, args.dst)
    except (BagError, OSError) as exc:
        print(f"bag_cli: {exc}", file=sys.stderr)
        return 1
    print(f"bag_cli: recovered {count} messages into {args.dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
