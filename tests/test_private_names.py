"""scripts/check-private-names flags other packages' private names, and only those (issue 14).

Each test writes a small source tree and runs the check's functions (scripts/private_names.py) on it.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("private_names", SCRIPTS / "private_names.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("private_names", module)  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


pn = _load()


def write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text))
    return root


def found(root: Path, files: dict[str, str]) -> set[tuple[str, int, str, str]]:
    findings, errors = pn.scan(write(root, files))
    assert errors == []
    return {(f.path, f.line, f.name, f.kind) for f in findings}


def names(root: Path, files: dict[str, str]) -> dict[str, str]:
    return {name: kind for _, _, name, kind in found(root, files)}


def test_private_module_paths_are_flagged(tmp_path: Path) -> None:
    got = found(
        tmp_path,
        {
            "worldgen/a.py": """\
                import foo._bar
                from foo._bar import baz
                from opensimplex.internals import _init, _noise2
                from numba.cpython.unsafe.numbers import trailing_zeros
                from foo import internals
                from uvicorn.protocols.http.httptools_impl import STATUS_LINE
            """
        },
    )
    assert got == {
        ("worldgen/a.py", 1, "foo._bar", "private module"),
        ("worldgen/a.py", 2, "foo._bar.baz", "private module"),
        ("worldgen/a.py", 3, "opensimplex.internals._init", "private module"),
        ("worldgen/a.py", 3, "opensimplex.internals._noise2", "private module"),
        ("worldgen/a.py", 4, "numba.cpython.unsafe.numbers.trailing_zeros", "private module"),
        ("worldgen/a.py", 5, "foo.internals", "private module"),
        ("worldgen/a.py", 6, "uvicorn.protocols.http.httptools_impl.STATUS_LINE", "private module"),
    }


def test_public_modules_and_dunders_are_not_flagged(tmp_path: Path) -> None:
    assert (
        found(
            tmp_path,
            {
                "server/a.py": """\
                    from __future__ import annotations
                    import _thread
                    import os
                    import numpy as np
                    from uvicorn import Config
                    print(np.__version__, np.__name__, np.__file__, os.path.join("a", "b"), Config)
                    os._exit(0)
                """
            },
        )
        == set()
    )


def test_private_names_of_other_packages_are_flagged_through_aliases(tmp_path: Path) -> None:
    got = names(
        tmp_path,
        {
            "server/a.py": """\
                import argparse
                import foo as f
                import foo.sub
                from foo import _y
                from foo import bar as b
                from locust.contrib.fasthttp import FastResponse

                def g(sub: argparse._SubParsersAction) -> None:
                    f._z
                    foo.sub._v
                    b._w()
                    getattr(f, "_q")
                    FastResponse._content
            """
        },
    )
    assert got == {
        "argparse._SubParsersAction": "private name",
        "foo._y": "private name",
        "foo._z": "private name",
        "foo.sub._v": "private name",
        "foo.bar._w": "private name",
        "foo._q": "private name",
        "locust.contrib.fasthttp.FastResponse._content": "private name",
    }


def test_the_projects_own_private_names_are_not_flagged(tmp_path: Path) -> None:
    got = found(
        tmp_path,
        {
            "worldgen/__init__.py": "",
            "worldgen/_impl.py": "def _helper() -> None: ...\n",
            "worldgen/a.py": """\
                from worldgen import _impl
                from worldgen._impl import _helper
                from . import _impl as again
                from ._impl import _helper as h2
                import server._private
                from chunk_set import _CHUNKS
                _impl._helper()
                server._private._thing
            """,
            "benchmarks/chunk_set.py": "_CHUNKS = ()\n",
            "tests/server_fixtures.py": "",
            "benchmarks/b.py": "from server_fixtures import _start\n",
        },
    )
    assert got == set()


def test_underscore_attributes_the_project_never_defines_are_flagged(tmp_path: Path) -> None:
    got = names(
        tmp_path,
        {
            "server/base.py": """\
                class Base:
                    __slots__ = ("_slot",)

                    def __init__(self) -> None:
                        self._mine = 1
                        setattr(self, "_set", 2)

                    def _helper(self) -> int:
                        return self._mine
            """,
            "server/sub.py": """\
                import collections
                from server.base import Base

                class Sub(Base):
                    def run(self, other: object, p: collections.Counter) -> None:
                        self._helper()          # defined in server/base.py
                        self._slot, self._set   # __slots__, setattr
                        self._unset_keepalive_if_required()   # inherited from another package
                        super()._reset()
                        other._private_state
                        p._replace(a=1)._asdict()   # namedtuple's public API
            """,
        },
    )
    assert got == {
        "self._unset_keepalive_if_required": "private attribute call",
        "super()._reset": "private attribute call",
        "other._private_state": "private attribute",
    }


def test_descriptor_slot_tricks_are_flagged_once_per_use(tmp_path: Path) -> None:
    got = found(
        tmp_path,
        {
            "worldgen/m.py": """\
                class SubMesh:
                    __slots__ = ("quads",)
                _SET = SubMesh.__dict__["quads"].__set__
                _ALL = tuple(SubMesh.__dict__[k].__get__ for k in ("quads",))
                def f(o: object) -> None:
                    o.__dict__.update(a=1)
                    print(type(o).__name__, o.__class__, o.__doc__, vars(o))
            """
        },
    )
    assert got == {
        ("worldgen/m.py", 3, "SubMesh.__dict__[].__set__", "descriptor slot"),
        ("worldgen/m.py", 4, "SubMesh.__dict__[].__get__", "descriptor slot"),
        ("worldgen/m.py", 6, "o.__dict__", "descriptor slot"),
    }


def test_ctypes_is_flagged(tmp_path: Path) -> None:
    got = found(
        tmp_path,
        {
            "worldgen/w.py": """\
                import ctypes
                new = ctypes.pythonapi.PyBytes_FromStringAndSize
                ctypes.memmove(0, b"x", 1)
            """,
            "server/h.py": """\
                import ctypes as C
                from ctypes import memmove, c_int
                C.memmove(0, b"", 0)
            """,
        },
    )
    assert got == {
        ("worldgen/w.py", 1, "ctypes", "ctypes import, needs review"),
        ("worldgen/w.py", 2, "ctypes.pythonapi", "ctypes raw memory"),
        ("worldgen/w.py", 3, "ctypes.memmove", "ctypes raw memory"),
        ("server/h.py", 1, "ctypes", "ctypes import, needs review"),
        ("server/h.py", 2, "ctypes", "ctypes import, needs review"),
        ("server/h.py", 2, "ctypes.memmove", "ctypes raw memory"),
        ("server/h.py", 3, "ctypes.memmove", "ctypes raw memory"),
    }


def test_uvicorn_protocol_subclasses_are_flagged(tmp_path: Path) -> None:
    got = found(
        tmp_path,
        {
            "server/limits.py": """\
                import uvicorn
                import uvicorn.protocols.http.h11_impl as h11
                from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

                class Guarded(HttpToolsProtocol): ...
                class Other(h11.H11Protocol): ...
                class Fine(uvicorn.Config): ...
            """
        },
    )
    assert got == {
        ("server/limits.py", 2, "uvicorn.protocols.http.h11_impl", "private module"),
        ("server/limits.py", 3, "uvicorn.protocols.http.httptools_impl.HttpToolsProtocol", "private module"),
        ("server/limits.py", 5, "uvicorn.protocols.http.httptools_impl.HttpToolsProtocol", "uvicorn protocol subclass"),
        ("server/limits.py", 6, "uvicorn.protocols.http.h11_impl.H11Protocol", "uvicorn protocol subclass"),
    }


def test_scanned_directories(tmp_path: Path) -> None:
    bad = "from foo import _x\n"
    got = {
        path
        for path, *_ in found(
            tmp_path,
            {
                "worldgen/a.py": bad,
                "server/sub/b.py": bad,
                "voxel_client/c.py": bad,
                "clients/python/voxel_client/d.py": bad,
                "loadtest/e.py": bad,
                "benchmarks/f.py": bad,
                "docker/warm-cache.py": bad,
                "docker/k8s/not_scanned.py": bad,
                "tests/test_not_scanned.py": bad,
                "worldgen/__pycache__/skipped.py": bad,
                "elsewhere/not_scanned.py": bad,
            },
        )
    }
    assert got == {
        "worldgen/a.py",
        "server/sub/b.py",
        "voxel_client/c.py",
        "clients/python/voxel_client/d.py",
        "loadtest/e.py",
        "benchmarks/f.py",
        "docker/warm-cache.py",
    }


TREE = {
    "worldgen/noise.py": "from opensimplex.internals import _init, _noise2\n",
    "worldgen/wire.py": "import ctypes\n",
}


def test_allowlisted_findings_pass(tmp_path: Path) -> None:
    write(tmp_path, TREE)
    allow = """\
        # a comment
        worldgen/noise.py  opensimplex.internals._init    # no public njit entry point
        worldgen/*.py      opensimplex.internals._noise*  # a glob of names

        worldgen/wire.py   ctypes                         # reviewed
    """
    report = pn.check(tmp_path, textwrap.dedent(allow))
    assert report.ok, list(pn.format_report(report, "allow.txt"))
    assert len(report.allowed) == 3


def test_unlisted_findings_fail(tmp_path: Path) -> None:
    write(tmp_path, TREE)
    report = pn.check(tmp_path, "worldgen/noise.py  opensimplex.internals._init*  # reason\n")
    assert not report.ok
    assert [str(f) for f in report.failing] == [
        "worldgen/noise.py:1: opensimplex.internals._noise2 (private module)",
        "worldgen/wire.py:1: ctypes (ctypes import, needs review)",
    ]


def test_stale_allowlist_lines_fail(tmp_path: Path) -> None:
    write(tmp_path, TREE)
    allow = (
        "worldgen/noise.py  opensimplex.internals._*  # reason\n"
        "worldgen/wire.py   ctypes                    # reason\n"
        "server/limits.py   self._gone                # was removed\n"
        "worldgen/other.py  ctypes                    # right name, wrong file\n"
    )
    report = pn.check(tmp_path, allow)
    assert not report.failing
    assert [(e.lineno, e.name) for e in report.stale] == [(3, "self._gone"), (4, "ctypes")]
    assert not report.ok
    lines = list(pn.format_report(report, "allow.txt"))
    assert "allow.txt:3: stale entry 'server/limits.py  self._gone' matches no finding" in lines


@pytest.mark.parametrize(
    "line",
    [
        "worldgen/wire.py  ctypes\n",  # no reason
        "worldgen/wire.py  ctypes  #   \n",  # empty reason
        "worldgen/wire.py  # reason\n",  # no name
        "worldgen/wire.py ctypes extra # reason\n",
    ],
)
def test_malformed_allowlist_lines_fail(tmp_path: Path, line: str) -> None:
    write(tmp_path, {"worldgen/wire.py": "import ctypes\n"})
    report = pn.check(tmp_path, line + "worldgen/wire.py  ctypes  # reviewed\n")
    assert report.errors and not report.ok


def test_the_command_prints_findings_and_a_summary(tmp_path: Path) -> None:
    write(tmp_path, TREE)
    allowlist = tmp_path / "allow.txt"
    allowlist.write_text("worldgen/noise.py  opensimplex.internals._*  # pinned\n")
    cmd = [sys.executable, str(SCRIPTS / "check-private-names"), "--root", str(tmp_path), "--allowlist", str(allowlist)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    out = proc.stdout.splitlines()
    assert out[:3] == [
        "worldgen/noise.py:1: opensimplex.internals._init (private module)  [allowlisted: pinned]",
        "worldgen/noise.py:1: opensimplex.internals._noise2 (private module)  [allowlisted: pinned]",
        "worldgen/wire.py:1: ctypes (ctypes import, needs review)",
    ]
    assert out[-1].startswith("private names: 3 finding(s) in 2 file(s), 2 allowlisted, 1 not allowlisted")
    assert out[-1].endswith("FAIL")

    (tmp_path / "worldgen/wire.py").write_text("import zlib\n")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout
    assert proc.stdout.splitlines()[-1].endswith(": OK")


def test_the_projects_allowlist_is_well_formed() -> None:
    entries, errors = pn.parse_allowlist((SCRIPTS / "private-names-allowlist.txt").read_text())
    assert errors == []
    assert entries, "the opensimplex entries stay"
