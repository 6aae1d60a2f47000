"""The ``worldgen`` command line: ``worldgen map`` renders a preview map of a world to a PNG."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Protocol, TextIO

from .errors import WorldgenError
from .world import World

__all__ = ["Subcommands", "add_map_command", "main", "run_map"]


class Subcommands(Protocol):
    """What ``argparse.ArgumentParser.add_subparsers()`` returns, as far as a command needs it."""

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser: ...


class ProgressBar:
    """A one-line progress bar on a terminal; plain percentage lines when not a terminal."""

    def __init__(self, label: str, stream: TextIO = sys.stderr) -> None:
        self.label = label
        self.stream = stream
        self.start = time.monotonic()
        self.last_pct = -1
        self.tty = stream.isatty()

    def __call__(self, done: int, total: int) -> None:
        pct = 100 * done // max(total, 1)
        if pct == self.last_pct:
            return
        if not self.tty and pct < 100 and pct - self.last_pct < 25:
            return
        self.last_pct = pct
        elapsed = time.monotonic() - self.start
        if self.tty:
            bar = "#" * (pct // 4) + "-" * (25 - pct // 4)
            end = "\n" if done >= total else ""
            self.stream.write(f"\r{self.label} [{bar}] {pct:3d}% {elapsed:5.1f}s{end}")
        else:
            self.stream.write(f"{self.label}: {pct}% ({elapsed:.1f}s)\n")
        self.stream.flush()


def add_map_command(sub: Subcommands) -> None:
    p = sub.add_parser("map", help="render a preview map (PNG) of a world region")
    p.add_argument("--seed", default="hello", help="world seed: a 64-bit integer or a text (default: hello)")
    p.add_argument("--x", type=int, default=None, help="world x of the map centre (default 0)")
    p.add_argument("--z", type=int, default=None, help="world z of the map centre (default 0)")
    p.add_argument("--size", type=int, default=512, help="width and height in pixels (default 512)")
    p.add_argument("--width", type=int, default=None, help="width in pixels (overrides --size)")
    p.add_argument("--height", type=int, default=None, help="height in pixels (overrides --size)")
    p.add_argument("--scale", type=int, default=4, help="voxels per pixel (default 4)")
    p.add_argument("--output", "-o", type=Path, default=Path("map.png"), help="output PNG file")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")
    p.set_defaults(func=run_map)


def run_map(args: argparse.Namespace) -> int:
    width = args.width or args.size
    height = args.height or args.size
    cx = 0 if args.x is None else args.x
    cz = 0 if args.z is None else args.z
    try:
        world = World(int(args.seed) if _is_int(args.seed) else args.seed)
        x0 = cx - (width * args.scale) // 2
        z0 = cz - (height * args.scale) // 2
        bar = None if args.quiet else ProgressBar(f"map {width}x{height} @ {args.scale} vox/px")
        png = world.render_map(x0, z0, width, height, args.scale, progress=bar)
    except WorldgenError as e:
        print(f"worldgen map: error: {e}", file=sys.stderr)
        return 2
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_bytes(png)
    if not args.quiet:
        span = f"x {x0}..{x0 + width * args.scale}, z {z0}..{z0 + height * args.scale}"
        print(f"wrote {args.output} ({len(png):,} bytes): seed {world.seed}, {span}", file=sys.stderr)
    return 0


def _is_int(text: str) -> bool:
    return text.lstrip("-").isdigit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="worldgen", description="voxel-worldgen: procedural voxel worlds")
    sub = parser.add_subparsers(dest="command", required=True)
    add_map_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
