"""Find uses of other packages' private names in the project's source (issue 14), statically.

Run as ``scripts/check-private-names`` (``.venv/bin/python scripts/check-private-names``); this module
holds the logic so that tests/test_private_names.py can call it on small trees. Every ``.py`` file under
worldgen/, server/, voxel_client/ (and clients/python/voxel_client/ once it moves there), loadtest/,
benchmarks/ and docker/*.py is parsed with ``ast``; nothing of the project is imported.

What counts as a private name of another package (a package other than the project's own: worldgen,
server, voxel_client, tests, loadtest, benchmarks and their helper modules):

- ``private module``: an import from a module path with a segment that starts with ``_`` (not a
  dunder such as ``__future__``) or is ``internals`` / ``internal`` / ``unsafe``, or from
  ``uvicorn.protocols`` (uvicorn's protocol classes are not its public API);
- ``private name``: ``from x import _y``, ``x._y`` or ``getattr(x, "_y")`` where ``x`` is an imported
  module of another package or a name imported from one (aliases are followed within the file);
- ``private attribute call`` / ``private attribute``: ``obj._y(...)`` / ``obj._y`` on any object
  (``self`` included: that is how an inherited private method is called) where no project file
  defines ``_y`` (as ``def _y``, ``class _y``, ``_y = ...``, ``obj._y = ...``, ``__slots__`` or
  ``setattr(obj, "_y", ...)``): an underscore name the project never defines is some other
  package's (namedtuple's ``_asdict``, ``_replace`` ... and Enum's ``_value_`` ... are public API);
- ``descriptor slot``: ``X.__dict__[...]`` (or a method of it) and ``.__get__`` / ``.__set__`` /
  ``.__delete__``, the slot tricks that bypass ``__setattr__``; ordinary dunders (``__name__``,
  ``__version__``, ``__file__`` ...) are not findings;
- ``ctypes``: any ``import ctypes`` (``ctypes import, needs review``) and every use of
  ``ctypes.pythonapi`` / ``ctypes.memmove`` (``ctypes raw memory``);
- ``uvicorn protocol subclass``: a class deriving from a class of ``uvicorn.protocols.*``.

Each finding must match a line of scripts/private-names-allowlist.txt, and each line there must match a
finding (a stale line fails too, so the list stays small). Exit status 0 when both hold, 1 otherwise.
"""

from __future__ import annotations

import argparse
import ast
import fnmatch
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Directories scanned recursively, and globs of single files, relative to the root.
SCAN_DIRS = ("worldgen", "server", "voxel_client", "clients/python/voxel_client", "loadtest", "benchmarks")
SCAN_GLOBS = ("docker/*.py",)
SKIP_DIRS = frozenset({"__pycache__", ".venv", "node_modules", ".git"})

# The project's own top-level packages; top-level modules of the directories that scripts and tests put
# on sys.path (benchmarks/chunk_set.py, tests/server_fixtures.py ...) are added per tree.
OWN_PACKAGES = frozenset(
    {"worldgen", "server", "voxel_client", "clients", "tests", "loadtest", "benchmarks", "docker", "scripts"}
)
SYS_PATH_DIRS = ("tests", "benchmarks", "loadtest", "docker", "scripts")

INTERNAL_SEGMENTS = frozenset({"internals", "internal", "unsafe"})
INTERNAL_PREFIXES = ("uvicorn.protocols",)
PUBLIC_UNDERSCORE_MODULES = frozenset({"_thread"})  # documented stdlib modules with a leading underscore
PUBLIC_UNDERSCORE_NAMES = frozenset({"os._exit"})  # documented module attributes with a leading underscore
# Documented attributes with a leading underscore: namedtuple's API and Enum's sunder names.
PUBLIC_UNDERSCORE_ATTRS = frozenset(
    {"_asdict", "_replace", "_make", "_fields", "_field_defaults", "_value_", "_name_", "_missing_"}
)
DESCRIPTOR_SLOTS = frozenset({"__get__", "__set__", "__delete__"})
CTYPES_RAW = frozenset({"pythonapi", "memmove"})


@dataclass(frozen=True, order=True)
class Finding:
    path: str  # relative to the root, with forward slashes
    line: int
    name: str
    kind: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.name} ({self.kind})"


@dataclass
class AllowEntry:
    lineno: int
    path_glob: str
    name: str
    reason: str
    used: bool = False

    def matches(self, finding: Finding) -> bool:
        if not fnmatch.fnmatchcase(finding.path, self.path_glob):
            return False
        if any(c in self.name for c in "*?"):
            return fnmatch.fnmatchcase(finding.name, self.name)
        return finding.name == self.name


@dataclass
class Report:
    findings: list[Finding]
    allowed: dict[Finding, AllowEntry] = field(default_factory=dict)
    stale: list[AllowEntry] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)  # unreadable sources, malformed allowlist lines

    @property
    def failing(self) -> list[Finding]:
        return [f for f in self.findings if f not in self.allowed]

    @property
    def ok(self) -> bool:
        return not self.failing and not self.stale and not self.errors


# --------------------------------------------------------------------------------------------- names


def is_dunder(name: str) -> bool:
    return len(name) > 4 and name.startswith("__") and name.endswith("__")


def is_private_segment(seg: str) -> bool:
    return (seg.startswith("_") and not is_dunder(seg)) or seg in INTERNAL_SEGMENTS


def is_private_module(path: str) -> bool:
    segments = path.split(".")
    if any(path == p or path.startswith(p + ".") for p in INTERNAL_PREFIXES):
        return True
    if segments[0] in PUBLIC_UNDERSCORE_MODULES:
        segments = segments[1:]
    return any(is_private_segment(s) for s in segments)


def render(node: ast.AST) -> str:
    """A short, space-free text for an expression: ``a.b[].c()`` (subscripts and calls elided)."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{render(node.value)}.{node.attr}"
    if isinstance(node, ast.Subscript):
        return f"{render(node.value)}[]"
    if isinstance(node, ast.Call):
        return f"{render(node.func)}()"
    return "?"


# --------------------------------------------------------------------------------------------- files


def source_files(root: Path) -> list[Path]:
    files: set[Path] = set()
    for d in SCAN_DIRS:
        base = root / d
        if base.is_dir():
            for p in base.rglob("*.py"):
                if not SKIP_DIRS.intersection(p.relative_to(root).parts):
                    files.add(p)
    for pattern in SCAN_GLOBS:
        files.update(p for p in root.glob(pattern) if p.is_file())
    return sorted(files)


def own_modules(root: Path) -> set[str]:
    """Top-level names that are the project's: its packages and the helper modules of its script dirs."""
    own = set(OWN_PACKAGES)
    for d in SYS_PATH_DIRS:
        base = root / d
        if base.is_dir():
            own.update(p.stem for p in base.glob("*.py"))
            own.update(p.name for p in base.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    return own


def defined_underscore_names(trees: Iterable[ast.AST]) -> set[str]:
    """Every underscore name the project's files define: defs, classes, assignments, slots, setattr."""
    names: set[str] = set()

    def add(name: str) -> None:
        if name.startswith("_"):
            names.add(name)

    def add_target(target: ast.AST) -> None:
        if isinstance(target, ast.Name):
            add(target.id)
        elif isinstance(target, ast.Attribute):
            add(target.attr)
        elif isinstance(target, (ast.Tuple, ast.List)):
            for elt in target.elts:
                add_target(elt)
        elif isinstance(target, ast.Starred):
            add_target(target.value)

    for tree in trees:
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                add(node.name)
            elif isinstance(node, ast.Assign):
                for t in node.targets:
                    add_target(t)
                if any(isinstance(t, ast.Name) and t.id == "__slots__" for t in node.targets):
                    for c in ast.walk(node.value):
                        if isinstance(c, ast.Constant) and isinstance(c.value, str):
                            add(c.value)
            elif isinstance(node, (ast.AnnAssign, ast.AugAssign, ast.For, ast.AsyncFor)):
                add_target(node.target)
            elif isinstance(node, ast.withitem) and node.optional_vars is not None:
                add_target(node.optional_vars)
            elif isinstance(node, ast.NamedExpr):
                add_target(node.target)
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id == "setattr"
                and len(node.args) >= 2
                and isinstance(node.args[1], ast.Constant)
                and isinstance(node.args[1].value, str)
            ):
                add(node.args[1].value)
    return names


# --------------------------------------------------------------------------------------------- checks


class _FileChecker:
    def __init__(self, path: str, tree: ast.Module, own: set[str], defined: set[str]) -> None:
        self.path = path
        self.tree = tree
        self.own = own
        self.defined = defined
        self.bindings: dict[str, str] = {}  # local name -> dotted path in another package
        self.own_bound: set[str] = set()  # local names bound to the project's own modules
        self.findings: list[Finding] = []
        self.parents: dict[ast.AST, ast.AST] = {}
        self.covered: set[ast.AST] = set()  # inner nodes of a chain already reported

    def add(self, node: ast.AST, name: str, kind: str) -> None:
        self.findings.append(Finding(self.path, getattr(node, "lineno", 0), name, kind))

    def external(self, module: str) -> bool:
        return module.split(".")[0] not in self.own

    def qualify(self, node: ast.AST) -> str | None:
        """The dotted path in another package that a Name / Attribute chain stands for, if any."""
        if isinstance(node, ast.Name):
            return self.bindings.get(node.id)
        if isinstance(node, ast.Attribute):
            base = self.qualify(node.value)
            return None if base is None else f"{base}.{node.attr}"
        return None

    def run(self) -> list[Finding]:
        for node in ast.walk(self.tree):
            for child in ast.iter_child_nodes(node):
                self.parents[child] = node
        for node in ast.walk(self.tree):
            if isinstance(node, ast.Import):
                self.check_import(node)
            elif isinstance(node, ast.ImportFrom):
                self.check_import_from(node)
        for node in ast.walk(self.tree):  # outer nodes before the nodes inside them
            if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load):
                self.check_attribute(node)
            elif isinstance(node, ast.Call):
                self.check_call(node)
            elif isinstance(node, ast.ClassDef):
                self.check_class(node)
        return self.findings

    def check_import(self, node: ast.Import) -> None:
        for alias in node.names:
            module = alias.name
            if not self.external(module):
                self.own_bound.add(alias.asname or module.split(".")[0])
                continue
            if alias.asname:
                self.bindings[alias.asname] = module
            else:
                top = module.split(".")[0]
                self.bindings[top] = top
            if module == "ctypes" or module.startswith("ctypes."):
                self.add(node, module, "ctypes import, needs review")
            elif is_private_module(module):
                self.add(node, module, "private module")

    def check_import_from(self, node: ast.ImportFrom) -> None:
        module = node.module or ""
        if node.level or not module or not self.external(module):
            self.own_bound.update(a.asname or a.name for a in node.names)
            return  # relative imports and the project's own modules
        if module == "ctypes" or module.startswith("ctypes."):
            self.add(node, module, "ctypes import, needs review")
        private_module = is_private_module(module)
        for alias in node.names:
            if alias.name == "*":
                if private_module:
                    self.add(node, f"{module}.*", "private module")
                continue
            full = f"{module}.{alias.name}"
            self.bindings[alias.asname or alias.name] = full
            if private_module:
                self.add(node, full, "private module")
            elif is_private_segment(alias.name) and full not in PUBLIC_UNDERSCORE_NAMES:
                kind = "private name" if alias.name.startswith("_") else "private module"
                self.add(node, full, kind)
            elif module == "ctypes" and alias.name in CTYPES_RAW:
                self.add(node, full, "ctypes raw memory")

    def check_attribute(self, node: ast.Attribute) -> None:
        if node in self.covered:
            return
        attr = node.attr
        if attr in DESCRIPTOR_SLOTS:
            self.add(node, render(node), "descriptor slot")
            self.cover(node.value)
            return
        if attr == "__dict__":
            parent = self.parents.get(node)
            if (isinstance(parent, ast.Subscript) and parent.value is node) or (
                isinstance(parent, ast.Attribute) and parent.value is node
            ):
                self.add(node, render(node), "descriptor slot")
            return
        root = node.value
        while isinstance(root, ast.Attribute):
            root = root.value
        if isinstance(root, ast.Name) and root.id in self.own_bound:
            return  # the project's own module or name
        base = self.qualify(node.value)
        if base is None:  # an attribute of some object: private if the project never defines the name
            if (
                attr.startswith("_")
                and not is_dunder(attr)
                and attr not in PUBLIC_UNDERSCORE_ATTRS
                and attr not in self.defined
            ):
                parent = self.parents.get(node)
                called = isinstance(parent, ast.Call) and parent.func is node
                self.add(node, render(node), "private attribute call" if called else "private attribute")
            return
        full = f"{base}.{attr}"
        if base == "ctypes" and attr in CTYPES_RAW:
            self.add(node, full, "ctypes raw memory")
        elif (
            attr.startswith("_")
            and not is_dunder(attr)
            and full not in PUBLIC_UNDERSCORE_NAMES
            and not is_private_module(base)  # a private module's import is reported already
        ):
            self.add(node, full, "private name")

    def cover(self, node: ast.AST) -> None:
        while isinstance(node, (ast.Attribute, ast.Subscript, ast.Call)):
            self.covered.add(node)
            node = node.func if isinstance(node, ast.Call) else node.value

    def check_call(self, node: ast.Call) -> None:
        func = node.func
        if (
            isinstance(func, ast.Name)
            and func.id in {"getattr", "setattr", "hasattr", "delattr"}
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
            and isinstance(node.args[1].value, str)
        ):
            base = self.qualify(node.args[0])
            attr = node.args[1].value
            if base is not None and attr.startswith("_") and not is_dunder(attr) and not is_private_module(base):
                self.add(node, f"{base}.{attr}", "private name")
            return

    def check_class(self, node: ast.ClassDef) -> None:
        for base in node.bases:
            full = self.qualify(base)
            if full is not None and any(full.startswith(p + ".") for p in INTERNAL_PREFIXES):
                self.add(base, full, "uvicorn protocol subclass")


def scan(root: Path) -> tuple[list[Finding], list[str]]:
    """Findings of every source file under ``root`` (sorted), and the files that could not be parsed."""
    root = root.resolve()
    paths = source_files(root)
    trees: dict[str, ast.Module] = {}
    errors: list[str] = []
    for p in paths:
        rel = p.relative_to(root).as_posix()
        try:
            trees[rel] = ast.parse(p.read_text(encoding="utf-8"), filename=rel)
        except (SyntaxError, UnicodeDecodeError, OSError) as exc:
            errors.append(f"{rel}: cannot parse: {exc}")
    own = own_modules(root)
    defined = defined_underscore_names(trees.values())
    defined.update(n for p in paths for n in (p.stem, p.parent.name) if n.startswith("_"))
    findings: list[Finding] = []
    for rel, tree in trees.items():
        findings.extend(_FileChecker(rel, tree, own, defined).run())
    return sorted(set(findings)), errors


# --------------------------------------------------------------------------------------------- allowlist


def parse_allowlist(text: str) -> tuple[list[AllowEntry], list[str]]:
    entries: list[AllowEntry] = []
    errors: list[str] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        body, sep, reason = line.partition("#")
        fields = body.split()
        if len(fields) != 2 or not sep or not reason.strip():
            errors.append(f"allowlist line {lineno}: expected 'path-glob  name  # reason', got {raw!r}")
            continue
        entries.append(AllowEntry(lineno, fields[0], fields[1], reason.strip()))
    return entries, errors


def check(root: Path, allowlist_text: str) -> Report:
    findings, errors = scan(root)
    entries, allow_errors = parse_allowlist(allowlist_text)
    report = Report(findings, errors=errors + allow_errors)
    for f in findings:
        for entry in entries:
            if entry.matches(f):
                entry.used = True
                report.allowed.setdefault(f, entry)
    report.stale = [e for e in entries if not e.used]
    return report


def format_report(report: Report, allowlist_name: str) -> Iterator[str]:
    for f in report.findings:
        entry = report.allowed.get(f)
        yield f"{f}  [allowlisted: {entry.reason}]" if entry else str(f)
    for e in report.stale:
        yield f"{allowlist_name}:{e.lineno}: stale entry '{e.path_glob}  {e.name}' matches no finding"
    yield from report.errors
    files = len({f.path for f in report.findings})
    stale = len(report.stale)
    yield (
        f"private names: {len(report.findings)} finding(s) in {files} file(s), {len(report.allowed)} allowlisted, "
        f"{len(report.failing)} not allowlisted, {stale} stale allowlist entr{'y' if stale == 1 else 'ies'}, "
        f"{len(report.errors)} error(s): {'OK' if report.ok else 'FAIL'}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=ROOT, help="the project root (default: this checkout)")
    ap.add_argument("--allowlist", type=Path, help="default: ROOT/scripts/private-names-allowlist.txt")
    args = ap.parse_args(argv)
    root = args.root.resolve()
    allowlist = args.allowlist or root / "scripts" / "private-names-allowlist.txt"
    text = allowlist.read_text(encoding="utf-8") if allowlist.exists() else ""
    report = check(root, text)
    try:
        name = allowlist.resolve().relative_to(root).as_posix()
    except ValueError:
        name = str(allowlist)
    for line in format_report(report, name):
        print(line)
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
