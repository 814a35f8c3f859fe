"""The package's layers: data flows one way, so no module imports a layer above its own.

Layers, bottom to top (README, Layout); the flat modules (errors, rotations, atomic, ...) are
below them all, and import only each other. Lazy imports inside functions count too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import roofing_pipeline

LAYERS = (
    "markers",
    "osim",
    "model",
    "ik",
    "subject",
    "osim_import",
    "trial",
    "cameras",
    "config",
    "dataset",
    "session",
    "report",
    "demo",
    "cli",
)
PACKAGE = Path(roofing_pipeline.__file__).parent


def _layer(module: str) -> int:
    """-1 for the flat bottom modules, else the index in LAYERS."""
    top = module.split(".")[1] if "." in module else ""
    return LAYERS.index(top) if top in LAYERS else -1


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.append(node.module)
        elif isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
    return [m for m in found if m.startswith("roofing_pipeline.")]


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_every_package_module_is_in_a_layer():
    tops = {p.name.removesuffix(".py") for p in PACKAGE.iterdir() if not p.name.startswith("_")}
    flat = {"atomic", "errors", "names", "provenance", "resources", "rotations", "rules"}
    flat |= {"toml_compat"}
    assert tops - {"__pycache__"} == set(LAYERS) | flat | {"worker_warnings"}


def test_no_module_imports_a_layer_above_its_own():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        me = _module(path)
        for target in _imports(path):
            if _layer(target) > _layer(me):
                upward.append(f"{me} imports {target}")
    assert upward == []
