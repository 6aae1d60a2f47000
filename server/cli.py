"""The ``worldgen`` command: ``worldgen serve`` runs the HTTP service, ``worldgen map`` draws a map.

Kept light to import (spawned pool workers re-import the console script's module).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import uvicorn

    from server.settings import Settings

__all__ = ["build_parser", "main", "uvicorn_config"]


def _add_serve(sub: Any) -> None:
    p = sub.add_parser(
        "serve",
        help="run the HTTP service (uvicorn with uvloop and httptools)",
        description="Run the HTTP service. Options override WORLDGEN_* environment settings.",
    )
    p.add_argument("--host", help="interface to listen on (WORLDGEN_HOST, default 127.0.0.1)")
    p.add_argument("--port", type=int, help="TCP port (WORLDGEN_PORT, default 8000)")
    p.add_argument("--workers", type=int, help="pool processes (WORLDGEN_WORKERS, default: cores)")
    p.add_argument("--log-level", help="critical|error|warning|info|debug (WORLDGEN_LOG_LEVEL)")
    p.add_argument("--json-logs", action="store_true", default=None, help="one JSON object per log line")
    p.set_defaults(func=_serve)


def uvicorn_config(settings: Settings) -> uvicorn.Config:
    """The uvicorn configuration the service runs with (uvloop, httptools; never reload), for
    ``settings``: uvicorn's public options only."""
    import uvicorn

    from server.app import create_app
    from server.logs import log_config

    app = create_app(settings)
    return uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        loop="uvloop",
        http="httptools",
        limit_concurrency=settings.limit_concurrency,
        backlog=settings.backlog,
        timeout_keep_alive=settings.keep_alive_timeout,
        reload=False,
        ws="auto",
        ws_max_size=settings.ws_max_size,
        ws_per_message_deflate=settings.ws_per_message_deflate,
        lifespan="on",
        log_config=log_config(settings.log_level, settings.json_logs),
        log_level=settings.log_level,
        access_log=settings.access_log,
        server_header=False,
        proxy_headers=True,
        forwarded_allow_ips=settings.forwarded_allow_ips,
        timeout_graceful_shutdown=settings.graceful_timeout,
    )


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.settings import Settings

    overrides = {
        k: v
        for k, v in {
            "host": args.host,
            "port": args.port,
            "workers": args.workers,
            "log_level": args.log_level,
            "json_logs": args.json_logs,
        }.items()
        if v is not None
    }
    settings = Settings(**overrides)
    config = uvicorn_config(settings)
    host = f"[{settings.host}]" if ":" in settings.host else settings.host
    base = f"http://{host}:{settings.port}"
    print(f"worldgen: serving on {base} with {settings.workers} pool workers", flush=True)
    print(f"worldgen: API docs at {base}/docs, readiness at {base}/readyz", flush=True)
    print(f"worldgen: viewer at {base}/viewer", flush=True)
    # uvicorn re-raises the captured Ctrl-C after its graceful shutdown.
    with contextlib.suppress(KeyboardInterrupt):
        uvicorn.Server(config).run()
    return 0


def _add_map(sub: Any) -> None:
    """``worldgen map``: the library's own command (worldgen.cli), unchanged."""
    from worldgen.cli import add_map_command

    add_map_command(sub)


class _Version(argparse.Action):
    """``--version``: prints the versions and exits (worldgen is imported only when asked: it is slow)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help="print the versions and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: object, **kwargs: object) -> None:
        from server.metrics import build_labels

        package, generator, formats = build_labels()
        print(f"worldgen {package} (generator {generator}, wire formats {formats})")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="worldgen", description="Procedural voxel world generation.")
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_serve(sub)
    _add_map(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    result = args.func(args)
    return int(result or 0)


if __name__ == "__main__":
    raise SystemExit(main())
