"""The HTTP adapter around the worldgen library.

Data flow: *request -> validation -> cache -> single-flight -> process pool (fill, mesh, encode) ->
cache -> compressed variant -> response*.

This package is deliberately light to import: worker processes import :mod:`server.pool.worker` through
it, and numba must not be imported before the worker's initializer has set ``NUMBA_NUM_THREADS``.
Import :func:`server.app.create_app` and :class:`server.settings.Settings` from their modules.
"""

__all__: list[str] = []
