"""HTTP helpers for immutable, content-negotiated binary bodies (ETag, 304, Accept-Encoding)."""

from __future__ import annotations

from starlette.requests import Request
from starlette.responses import Response

from .metrics import Metrics
from .service import Body, ChunkService, Encoding, variant_etag

__all__ = ["IMMUTABLE", "body_response", "etag_matches", "negotiate_encoding", "not_modified"]

IMMUTABLE = "public, max-age=31536000, immutable"
_PREFERENCE: tuple[Encoding, ...] = ("zstd", "gzip")


def negotiate_encoding(accept_encoding: str | None) -> Encoding:
    """Pick zstd, then gzip, when accepted with q > 0; otherwise identity."""
    if not accept_encoding:
        return "identity"
    accepted: dict[str, float] = {}
    for item in accept_encoding.split(","):
        name, _, params = item.strip().partition(";")
        q = 1.0
        for param in params.split(";"):
            key, _, value = param.strip().partition("=")
            if key.strip().lower() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        accepted[name.strip().lower()] = q
    for enc in _PREFERENCE:
        if accepted.get(enc, 0.0) > 0:
            return enc
    if accepted.get("*", 0.0) > 0 and "gzip" not in accepted:
        return "gzip"
    return "identity"


def etag_matches(if_none_match: str | None, etag: str) -> bool:
    """Weak comparison (RFC 9110 13.1.2) of ``If-None-Match`` against ``etag``."""
    if not if_none_match:
        return False
    if if_none_match.strip() == "*":
        return True
    for tag in if_none_match.split(","):
        tag = tag.strip()
        if tag.startswith("W/"):
            tag = tag[2:]
        if tag == etag:
            return True
    return False


def _headers(etag: str, encoding: Encoding, cache_control: str) -> dict[str, str]:
    headers = {"ETag": etag, "Cache-Control": cache_control, "Vary": "Accept-Encoding"}
    if encoding != "identity":
        headers["Content-Encoding"] = encoding
    return headers


def not_modified(request: Request, etag: str, cache_control: str = IMMUTABLE) -> Response | None:
    """A 304 if the client already holds the representation it would be sent, else None."""
    encoding = negotiate_encoding(request.headers.get("accept-encoding"))
    tag = variant_etag(etag, encoding)
    if etag_matches(request.headers.get("if-none-match"), tag):
        return Response(status_code=304, headers=_headers(tag, encoding, cache_control))
    return None


async def body_response(
    request: Request,
    chunks: ChunkService,
    metrics: Metrics,
    body: Body,
    media_type: str,
    cache_control: str = IMMUTABLE,
) -> Response:
    """The body in the negotiated content coding, with its strong ETag and caching headers."""
    encoding = negotiate_encoding(request.headers.get("accept-encoding"))
    data = await chunks.encoded(body, encoding)
    metrics.bytes_served.labels(encoding).inc(len(data))
    headers = _headers(variant_etag(body.etag, encoding), encoding, cache_control)
    return Response(data, media_type=media_type, headers=headers)
