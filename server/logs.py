"""Logging configuration for the service: plain text or one JSON object per line."""

from __future__ import annotations

import json
import logging
import time
from typing import Any

__all__ = ["ClientNoiseFilter", "JsonFormatter", "QuietAbort", "log_config"]


class QuietAbort(Exception):
    """Raised by the app to make the ASGI server drop a connection it cannot end cleanly (ASGI has
    no other way to abort a response): e.g. an HTTP stream whose client stopped reading when the
    shutdown deadline came. The server logs it as "Exception in ASGI application" with a traceback;
    :class:`ClientNoiseFilter` turns that into one WARNING line with the exception's message."""


class ClientNoiseFilter(logging.Filter):
    """Rewrites uvicorn's records about a client's mistake into one line without a traceback.

    * "Invalid UTF-8 sequence received from client." (uvicorn's WebSocket layer, with the
      ``UnicodeDecodeError`` traceback; it closes the connection with 1007 itself): one INFO line.
    * "Exception in ASGI application" for a :class:`QuietAbort`: one WARNING line, its message.

    Every other record passes unchanged. Attached to the handlers of :func:`log_config`.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        if not record.name.startswith("uvicorn"):
            return True
        message = str(record.msg)
        exc = record.exc_info[1] if record.exc_info else None
        if message.startswith("Invalid UTF-8 sequence received from client"):
            _rewrite(record, logging.INFO, "WebSocket closed with 1007: a client sent a text message that is not UTF-8")
        elif message.startswith("Exception in ASGI application") and isinstance(exc, QuietAbort):
            _rewrite(record, logging.WARNING, str(exc))
        return True


def _rewrite(record: logging.LogRecord, level: int, message: str) -> None:
    record.levelno = level
    record.levelname = logging.getLevelName(level)
    record.msg = message
    record.args = None
    record.exc_info = None
    record.exc_text = None
    record.stack_info = None


class JsonFormatter(logging.Formatter):
    """``{"ts": ..., "level": ..., "logger": ..., "message": ...}`` per record (plus ``exc``)."""

    def format(self, record: logging.LogRecord) -> str:
        entry: dict[str, Any] = {
            "ts": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
            + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
        }
        if record.exc_info:
            entry["exc"] = self.formatException(record.exc_info)
        return json.dumps(entry, ensure_ascii=False)


def log_config(level: str, json_logs: bool) -> dict[str, Any]:
    """A ``logging.config.dictConfig`` dict for uvicorn's and the service's loggers."""
    formatter: dict[str, Any] = (
        {"()": "server.logs.JsonFormatter"}
        if json_logs
        else {"format": "%(asctime)s %(levelname)-7s %(name)s: %(message)s"}
    )
    upper = level.upper()
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"default": formatter},
        "filters": {"client_noise": {"()": "server.logs.ClientNoiseFilter"}},
        "handlers": {
            "default": {"class": "logging.StreamHandler", "formatter": "default", "filters": ["client_noise"]}
        },
        "loggers": {
            "uvicorn": {"handlers": ["default"], "level": upper, "propagate": False},
            "uvicorn.error": {"level": upper},
            "uvicorn.access": {"handlers": ["default"], "level": upper, "propagate": False},
            "server": {"handlers": ["default"], "level": upper, "propagate": False},
        },
    }
