"""Dependencies run one way: algorithms -> goal layer -> envs; the harness, the zoo and plotting sit on top.

Every import of a ``sb3_goalgan`` module (top-level or inside a function) is read from the source, so a lazy
upward import fails here too.
"""

from __future__ import annotations

import ast
import os

import pytest

PACKAGE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "sb3_goalgan")
BELOW = {"common", "envs"}
#: part -> the parts it may import (itself always).
ALLOWED = {
    "common": set(),
    "envs": {"common"},
    "checkpoint": {"common"},
    "goals": BELOW,
    "goalgan": BELOW | {"goals"},
    "demos": BELOW | {"goals"},
    "goalgail": BELOW | {"goals", "demos"},
    "plotting": BELOW | {"goals", "goalgan"},
    "experiments": BELOW | {"goals", "goalgan", "goalgail", "demos", "checkpoint"},
    "zoo": BELOW | {"goals", "goalgan", "goalgail", "demos", "checkpoint", "plotting", "experiments"},
    "demo": BELOW | {"experiments", "plotting"},
    "__init__": BELOW | {"goals", "goalgan", "goalgail", "demos"},
}


def _modules():
    for folder, _, files in os.walk(PACKAGE):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, PACKAGE).split(os.sep)
                yield path, rel[0][: -len(".py")] if len(rel) == 1 else rel[0]


def _imports(path: str) -> set[str]:
    with open(path) as f:
        tree = ast.parse(f.read())
    parts = set()
    for node in ast.walk(tree):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
        for name in names:
            if name == "sb3_goalgan" and isinstance(node, ast.ImportFrom):
                parts.update(a.name for a in node.names)
            elif name.startswith("sb3_goalgan."):
                parts.add(name.split(".")[1])
    return parts


@pytest.mark.parametrize(("path", "part"), sorted(_modules()))
def test_imports_point_down(path, part):
    assert part in ALLOWED, f"{path}: a new part of the package; place it in ALLOWED"
    upward = _imports(path) - ALLOWED[part] - {part}
    assert not upward, f"{os.path.relpath(path, PACKAGE)} imports {sorted(upward)}, above or beside {part}"
