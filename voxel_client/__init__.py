"""A typed Python client of the voxel-worldgen service (httpx and websockets; sync and asyncio).

::

    from voxel_client import Client

    with Client("http://127.0.0.1:8000", seed="hello") as client:
        mesh = client.get_mesh(0, 2, 0)                    # worldgen.wire.DecodedMesh (numpy arrays)
        blocks = client.get_voxels(0, 2, 0, padding=0)     # uint8[32, 32, 32], indexed [x, y, z]
        for coord, mesh in client.stream_region(0, 2, 0, radius=4):   # every chunk once, nearest first
            ...

:class:`AsyncClient` has the same methods (awaited; streams are async iterators) plus
:meth:`AsyncClient.session`, the WebSocket that follows a moving position. Meshes are decoded with
the library's own decoder (:func:`worldgen.wire.decode_mesh`); docs/client.md has the details.
This package never imports the server.
"""

from __future__ import annotations

from worldgen.coords import ChunkCoord
from worldgen.wire import DecodedMesh, DecodedSubMesh

from ._async import AsyncChunkStream, AsyncClient
from ._errors import (
    BadRequest,
    ClientError,
    HTTPStatusError,
    NotFound,
    Overloaded,
    PayloadTooLarge,
    ProtocolError,
    ServerError,
    SessionError,
    StreamIncomplete,
    TooManyStreams,
    TransportError,
)
from ._protocol import FrameReader, MeshOptions
from ._session import ChunkError, Plan, Session
from ._sync import ChunkStream, Client

__all__ = [
    "AsyncChunkStream",
    "AsyncClient",
    "BadRequest",
    "ChunkCoord",
    "ChunkError",
    "ChunkStream",
    "Client",
    "ClientError",
    "DecodedMesh",
    "DecodedSubMesh",
    "FrameReader",
    "HTTPStatusError",
    "MeshOptions",
    "NotFound",
    "Overloaded",
    "PayloadTooLarge",
    "Plan",
    "ProtocolError",
    "ServerError",
    "Session",
    "SessionError",
    "StreamIncomplete",
    "TooManyStreams",
    "TransportError",
]
