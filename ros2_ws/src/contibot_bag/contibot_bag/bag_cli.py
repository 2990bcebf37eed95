"""Bag tools: ``recover SRC DST`` rewrites what is intact in a bag into a new, complete one;
``info BAG`` prints what a bag holds, as ``ros2 bag info`` does (contibot_bag.info).

    python -m contibot_bag.bag_cli recover BROKEN_BAG NEW_BAG_DIR
    python -m contibot_bag.bag_cli info BAG

SRC is a bag folder or one .mcap file: left by a killed recorder (no footer, no
metadata.yaml), or damaged (bad chunks, a damaged summary or metadata.yaml, a missing or
empty file of a split bag). Every message of every intact chunk is kept; what was skipped
is said on the result line. Exit 0 with one line on stdout, or 1 with one line on stderr
when nothing can be recovered. ``info`` exits 1 with one line on stderr for a bag that is
missing or damaged.
"""
from __future__ import annotations

import argparse
import sys

from .bag import BagError, one_line, recover
from .info import bag_info


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="contibot bag tools")
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("recover", help="recover a truncated or damaged bag into a new, indexed bag")
    rec.add_argument("src")
    rec.add_argument("dst")
    inf = sub.add_parser("info", help="what a bag holds, as ros2 bag info prints it")
    inf.add_argument("bag", help="a bag folder or one .mcap file")
    args = parser.parse_args(argv)
    notes: list[str] = []
    try:
        if args.command == "info":
            print(bag_info(args.bag))
            return 0
        count = recover(args.src, args.dst, notes)
    except (BagError, OSError) as exc:
        print(f"bag_cli: {one_line(exc)}", file=sys.stderr)
        return 1
    skipped = f" (skipped: {'; '.join(notes)})" if notes else ""
    print(one_line(f"bag_cli: recovered {count} messages into {args.dst}{skipped}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
