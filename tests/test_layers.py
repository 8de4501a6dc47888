"""The package's layers only point down (docs/architecture.md): every cross-package import goes to a lower layer.

The test reads every module's imports (module level and inside functions) with ``ast``; a package may
import its own modules freely, and another package only when that one sits in a lower layer.
"""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "matforge"

#: Lowest first; a unit is a top-level module or package, or a sub-package of materials and methods.
LAYERS = [
    ["_version", "errors", "_callable"],
    ["devices", "threads", "progress"],
    ["materials.maps"],
    ["materials.procedural", "materials.derived", "materials.texture_sets", "imaging", "quilting", "perceptual"],
    ["render"],
    ["io"],
    ["simulation"],
    ["methods.heuristic"],
    ["methods.relief"],
    ["methods.stationary", "methods.egsr2020", "methods.flatbed", "sizing"],
    ["methods.registry"],
    ["export"],
    ["eval"],
    ["viewer"],
    ["pipeline"],
    ["api"],
    [""],  # the package root (matforge/__init__.py): the version and the API, imported on first use
    ["cli"],
    ["__main__"],
]
LAYER = {unit: i for i, units in enumerate(LAYERS) for unit in units}


def unit_of(module: str) -> str:
    """``matforge.methods.egsr2020.train`` -> ``methods.egsr2020``; ``matforge`` -> ``""``."""
    parts = module.split(".")[1:]
    if parts[:1] in (["methods"], ["materials"]) and len(parts) >= 2:
        return ".".join(parts[:2])
    return parts[0] if parts else ""


def imports() -> list[tuple[str, str, int]]:
    """``(importing module, imported module, line)`` for every ``matforge`` import in the source tree."""
    found = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        module = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "matforge":
                package = SRC.parent.joinpath(*node.module.split("."))
                for a in node.names:  # from matforge.materials import procedural -> matforge.materials.procedural
                    sub = package / a.name
                    is_module = package.is_dir() and (sub.is_dir() or sub.with_suffix(".py").is_file())
                    found.append((module, f"{node.module}.{a.name}" if is_module else node.module, node.lineno))
            elif isinstance(node, ast.Import):
                found += [(module, a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "matforge"]
    return found


def test_every_unit_has_a_layer():
    units = {unit_of(m) for m, _, _ in imports()} | {unit_of(t) for _, t, _ in imports()}
    assert sorted(u for u in units if u not in LAYER) == []


def test_imports_only_point_down():
    upward = []
    for module, target, line in imports():
        a, b = unit_of(module), unit_of(target)
        if a != b and LAYER[b] >= LAYER[a]:
            upward.append(f"{module}:{line} imports {target} ({a} is layer {LAYER[a]}, {b} is layer {LAYER[b]})")
    assert upward == []


def test_the_layer_table_is_the_documented_one():
    doc = (SRC.parents[1] / "docs" / "architecture.md").read_text(encoding="utf-8")
    for units in LAYERS:
        for unit in units:
            if unit:
                assert f"`{unit}`" in doc, unit


def test_every_method_is_registered_with_one_interface():
    """The registry names each method once, with its input, paper, config class and recover function; the
    capture's methods and the scan method are there, and an unknown name is a UserError listing the choices."""
    import pytest

    from matforge.errors import UserError
    from matforge.methods.registry import SOURCES, get, methods

    table = methods()
    assert {"stationary", "heuristic", "gan", "flatbed"} <= set(table)
    assert all(m.source in SOURCES and callable(m.recover) and m.paper for m in table.values())
    assert get("flatbed", "scan").paper == "flatbed 2025" and get("gan").paper == "EGSR 2020"
    with pytest.raises(UserError, match="use one of stationary, heuristic, gan"):
        get("flatbed", "photo")
