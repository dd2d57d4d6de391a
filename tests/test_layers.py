"""The package's layers (docs/architecture.md): every import, at module level or inside a function,
points down or sideways, never up; taichi, pybullet and open3d each have one home; files are written
only by io, render (pictures) and the robot's own temporary URDF for pybullet."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "spraytaichi"
# top to bottom; a module may import its own layer and any layer below, and the shared base
LAYERS = [
    ["cli", "__main__"],
    ["runner", "scene", "sweep"],
    ["tasks", "studies"],
    ["render", "io"],
    ["cover", "paths", "robot"],
    ["surface", "geodesic", "deposition"],
    ["compute"],
]
BASE = {"__init__", "errors", "progress"}  # version, error types, progress lines: importable from anywhere
PLANNERS = {"cover", "paths", "robot"}
# where writing a file is allowed: (top-level part, module file) or a whole part
WRITERS = {"io", "render", ("robot", "urdf.py")}


def part_of(module: str) -> str:
    """'spraytaichi.paths.patterns' -> 'paths'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def layer_of(part: str) -> int | None:
    return next((i for i, names in enumerate(LAYERS) if part in names), None)


def module_name(path: Path) -> str:
    relative = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(relative.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file."""
    tree = ast.parse(path.read_text())
    annotations_only = type_checking_lines(tree)
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rsplit(".", 1)[0]
    found = []
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in annotations_only:
            continue
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name))
            if not node.module:  # from . import x: x may be a module of that package
                folder = PACKAGE.parent.joinpath(*name.split("."))
                found += [(node.lineno, f"{name}.{alias.name}") for alias in node.names
                          if (folder / f"{alias.name}.py").is_file() or (folder / alias.name).is_dir()]
    return found


def type_checking_lines(tree: ast.AST) -> set[int]:
    """Lines inside `if TYPE_CHECKING:` blocks (imports for annotations only, never executed)."""
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", "")) == "TYPE_CHECKING":
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_the_layer_table_names_every_part_of_the_package():
    parts = {part_of(module_name(path)) for path in SOURCES}
    unknown = {part for part in parts if layer_of(part) is None and part not in BASE}
    assert not unknown, f"parts missing from LAYERS in tests/test_layers.py and docs/architecture.md: {unknown}"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path):
    here = part_of(module_name(path))
    if here in BASE:
        return
    upward = []
    for line, name in imported_modules(path):
        if not name.startswith("spraytaichi"):
            continue
        there = part_of(name)
        if there in BASE:
            continue
        if layer_of(there) < layer_of(here):
            upward.append(f"line {line}: {name}")
        if here in ("render", "io") and there in PLANNERS:
            upward.append(f"line {line}: {name} (render and io draw and write data; they do not call planners)")
    assert not upward, f"{path.relative_to(PACKAGE)} imports upwards: {upward}"


@pytest.mark.parametrize("library, home", [("taichi", "compute"), ("pybullet", "robot"), ("open3d", "render"),
                                           ("dask", "compute"), ("distributed", "compute")])
def test_each_native_library_has_one_home(library, home):
    users = sorted(str(path.relative_to(PACKAGE)) for path in SOURCES
                   if any(name.split(".")[0] == library for _, name in imported_modules(path))
                   and part_of(module_name(path)) != home)
    assert users == [], f"{library} is imported outside {home}/: {users}"


# method calls that write files (np.savetxt, Path.write_text, figure.savefig, json.dump, np.save, ...)
WRITE_CALLS = {"savetxt", "write_text", "write_bytes", "savefig", "save", "savez", "tofile", "imwrite"}


def writes_files(path: Path) -> list[int]:
    """Lines that write a file: writer method calls, json.dump, or open(..., 'w'/'a'/'x')."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Call):
            continue
        attribute = isinstance(node.func, ast.Attribute)
        name = node.func.attr if attribute else getattr(node.func, "id", "")
        owner = getattr(node.func.value, "id", "") if attribute else ""
        if attribute and (name in WRITE_CALLS or (name == "dump" and owner == "json")):
            lines.append(node.lineno)
        elif name == "open":
            modes = [arg.value for arg in node.args[1:2] + [k.value for k in node.keywords if k.arg == "mode"]
                     if isinstance(arg, ast.Constant)]
            if any(isinstance(mode, str) and set(mode) & set("wax") for mode in modes):
                lines.append(node.lineno)
    return lines


def test_files_are_written_only_by_io_and_render():
    writers = {}
    for path in SOURCES:
        part = part_of(module_name(path))
        if part in WRITERS or (part, path.name) in WRITERS:
            continue
        lines = writes_files(path)
        if lines:
            writers[str(path.relative_to(PACKAGE))] = lines
    assert writers == {}, f"files written outside io/ and render/: {writers}"
