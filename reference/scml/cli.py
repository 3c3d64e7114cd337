"""The ``scml`` command line: a thin layer over the library functions."""
from __future__ import annotations

import argparse
import sys

from . import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scml", description="EXT_scml reference tools.")
    parser.add_argument("--version", action="version", version=f"scml {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="synthesise a small acquisition, fit every model, print speed and accuracy")
    demo.add_argument("--size", type=int, default=128, help="side of the synthetic image in pixels (default 128)")
    demo.add_argument("--seed", type=int, default=1, help="random seed of the scene (default 1)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "demo":
        from .demo import run_demo
        return run_demo(size=args.size, seed=args.seed)
    return 2


if __name__ == "__main__":
    sys.exit(main())
