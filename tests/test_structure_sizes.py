"""The structure rules, checked on the source with ast: no class or function in ras_mav/ or
sim/ longer than 150 lines, and no part reading another's private attributes.

Private reads: `obj._name` where obj is not `self`/`cls` and `_name` is a private name the
project defines (a `self._name`, a method, a module-level name). In ras_mav/ every such read
is refused, even inside one package, but for PACKAGE_PRIVATE; in sim/, tests/ and tools/ a
read is refused when no module of the reader's own package defines that name (so the tests
cannot reach into `link._...`, `tel._...`, `rec._...` or the SITL's internals). A name that
two packages both define is only caught where neither is the reader's: the check is a net,
not a proof.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

from tests.conftest import ROOT

MAX_LINES = 150
SIZED = ("ras_mav", "sim")
SCANNED = ("ras_mav", "sim", "tests", "tools")
# Over the limit today, in sim/ (another area, a larger rewrite): each may not grow, and
# leaves this table once it is under the limit.
KNOWN_LONG = {
    "sim/server.py:SitlServer": 340,
    "sim/rx.py:RxHandler": 247,
    "sim/autopilot.py:FlightController": 209,
}
# (package, name): a private attribute its own package's modules may read. Link._mav is the
# dialect object the link facades (action, offboard, telemetry, heartbeat, params) encode
# every message with; it is private to ras_mav/link (DESIGN: the protocol behind facades).
PACKAGE_PRIVATE = {("ras_mav/link", "_mav")}


def _files(root: Path, tops: tuple[str, ...]) -> list[Path]:
    return [p for top in tops if (root / top).is_dir() for p in sorted((root / top).rglob("*.py"))]


Def = ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef


def _defs(node: ast.AST, prefix: str = "") -> Iterator[tuple[str, Def]]:
    """(qualified name, node) of every class and function, nested ones too."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, Def):
            name = f"{prefix}{child.name}"
            yield name, child
            yield from _defs(child, name + ".")
        else:
            yield from _defs(child, prefix)


def long_defs(root: Path, tops: tuple[str, ...] = SIZED,
              max_lines: int = MAX_LINES) -> dict[str, int]:
    """`path:qualname` -> lines, for every class or function longer than max_lines."""
    found = {}
    for path in _files(root, tops):
        rel = path.relative_to(root).as_posix()
        for name, node in _defs(ast.parse(path.read_text())):
            lines = (node.end_lineno or node.lineno) - node.lineno + 1
            if lines > max_lines:
                found[f"{rel}:{name}"] = lines
    return found


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _defined_names(tree: ast.AST) -> set[str]:
    """The private names a module defines: functions, classes, assignments, self._x."""
    names: set[str] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(n.name)
        elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            names.add(n.id)
        elif isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store) \
                and isinstance(n.value, ast.Name) and n.value.id in ("self", "cls"):
            names.add(n.attr)
    return {n for n in names if _private(n)}


def _own(value: ast.expr) -> bool:
    """`self`, `cls` or `super()`: the object's own attributes."""
    if isinstance(value, ast.Name):
        return value.id in ("self", "cls")
    return isinstance(value, ast.Call) and isinstance(value.func, ast.Name) \
        and value.func.id == "super"


def private_reads(root: Path, tops: tuple[str, ...] = SCANNED,
                  strict: str = "ras_mav") -> list[str]:
    """`path:line: expr` for every refused read of another part's private attribute."""
    trees = {p: ast.parse(p.read_text()) for p in _files(root, tops)}
    owners: dict[str, set[str]] = defaultdict(set)
    for path, tree in trees.items():
        for name in _defined_names(tree):
            owners[name].add(path.parent.relative_to(root).as_posix())
    found = []
    for path, tree in trees.items():
        package = path.parent.relative_to(root).as_posix()
        in_strict = package == strict or package.startswith(strict + "/")
        for n in ast.walk(tree):
            if not isinstance(n, ast.Attribute) or not _private(n.attr) or _own(n.value):
                continue
            where = owners.get(n.attr)
            if not where or (package, n.attr) in PACKAGE_PRIVATE:
                continue  # not ours (a library's), or a documented package-private name
            if in_strict or package not in where:
                found.append(f"{path.relative_to(root).as_posix()}:{n.lineno}: "
                             f"{ast.unparse(n)}")
    return found


def test_no_class_or_function_is_longer_than_150_lines():
    found = long_defs(ROOT)
    new = {k: v for k, v in found.items() if k not in KNOWN_LONG}
    grown = {k: (v, KNOWN_LONG[k]) for k, v in found.items()
             if k in KNOWN_LONG and v > KNOWN_LONG[k]}
    shrunk = sorted(k for k in KNOWN_LONG if k not in found)  # under the limit: unlist it
    assert (new, grown, shrunk) == ({}, {}, [])


def test_no_part_reads_another_parts_private_attributes():
    assert private_reads(ROOT) == []


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return tmp_path


def test_the_checks_catch_what_they_are_for(tmp_path):
    body = "".join(f"    x{i} = {i}\n" for i in range(150))
    root = _tree(tmp_path, {
        "ras_mav/link/transport.py": "class Link:\n    def __init__(self):\n"
                                     "        self._stop = 1\n        self._mav = 2\n",
        "ras_mav/link/lockstep.py": "def run(link):\n    return link._stop, link._mav\n",
        "ras_mav/executive.py": "def fly(link, tel):\n    return link._mav, tel.x._stop\n",
        "ras_mav/big.py": f"def long():\n{body}\n\ndef short():\n    return 1\n",
        "sim/server.py": "class S:\n    def __init__(self):\n        self._sock = 1\n",
        "sim/rx.py": "def rx(srv):\n    return srv._sock\n",
        "tests/test_x.py": "import argparse\n\ndef test(srv, link):\n"
                           "    return srv._sock, link._stop, argparse._SubParsersAction\n",
    })
    assert long_defs(root) == {"ras_mav/big.py:long": 151}
    assert private_reads(root) == [
        "ras_mav/executive.py:2: link._mav",  # package-private to link/, not to ras_mav/
        "ras_mav/executive.py:2: tel.x._stop",
        "ras_mav/link/lockstep.py:2: link._stop",  # in ras_mav even a sibling may not
        "tests/test_x.py:4: srv._sock",
        "tests/test_x.py:4: link._stop",
    ]
