"""Imports flow one way: nothing in ras_mav outside ras_mav/cli imports ras_mav.cli."""

from __future__ import annotations

import ast

from tests.conftest import ROOT


def _imports(path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_nothing_imports_the_cli():
    pkg = ROOT / "ras_mav"
    offenders = []
    for path in sorted(pkg.rglob("*.py")):
        rel = path.relative_to(pkg)
        if rel.parts[0] == "cli" or rel.name == "__main__.py":
            continue
        offenders += [f"{rel}: {m}" for m in _imports(path)
                      if m == "ras_mav.cli" or m.startswith("ras_mav.cli.")]
    assert offenders == []


def test_parse_faults_lives_with_the_relay():
    from ras_mav.relay import parse_faults

    up, down = parse_faults(["both:loss=0.25", "up:outage=1,2"])
    assert up.loss == down.loss == 0.25 and up.outages == ((1.0, 2.0),) and not down.outages
