"""Layering: every import edge between the package's layers is one the table below allows (an
AST walk of every module, imports inside functions included); the numerical core and the analysis
import numpy, scipy and the standard library only; the command line imports no ROS module until a
subcommand needs it."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "hydro_iso"
ALLOWED_THIRD_PARTY = {"numpy", "scipy"}

#: layer -> the layers it may import (a layer is a sub-package or a top-level module of
#: hydro_iso; "hydro_iso" is the package's own __init__).  Bottom to top: the physics (core,
#: analysis), the files (bag), the ROS nodes, the process runner, then the fault scenarios and
#: benchmarks, then the command line.  Nobody imports cli; nodes and bag never import cli or
#: testing; bag never imports nodes.
ALLOWED_EDGES: dict[str, set[str]] = {
    "hydro_iso": set(),
    "contract": set(),
    "core": {"core"},
    "analysis": {"analysis", "core"},
    "config": {"core"},
    "bag": {"bag", "core", "analysis", "contract", "hydro_iso"},
    "nodes": {"nodes", "core", "bag", "config", "contract"},
    "runner": {"runner", "nodes", "core", "bag", "config"},
    "testing": {"testing", "runner", "nodes", "core", "analysis", "bag", "config", "contract"},
    "bench": {"bench", "runner", "nodes", "core", "analysis", "bag", "config", "contract"},
    "cli": {"cli", "bench", "testing", "runner", "nodes", "core", "analysis", "bag", "config",
            "contract"},
}
#: layer -> third-party distributions it may import (None: any); the bag layer and the runner
#: work on bytes, files and processes, so they stay free of rclpy and the message packages
ALLOWED_EXTERNAL: dict[str, set[str] | None] = {
    "hydro_iso": set(), "contract": set(), "core": {"numpy", "scipy"},
    "analysis": {"numpy", "scipy", "matplotlib"}, "config": {"yaml", "ament_index_python"},
    "bag": {"numpy", "yaml", "mcap", "rosbags", "lz4", "zstandard"}, "runner": {"yaml"},
    "nodes": None, "testing": None, "bench": None, "cli": None,
}


def layer_of(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else ("hydro_iso" if rel.stem == "__init__"
                                                    else rel.stem)


def imported_modules(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, absolute dotted name) of every import in ``path``, relative ones resolved."""
    package = ".".join(path.relative_to(root.parent).with_suffix("").parts)
    if path.name != "__init__.py":
        package = package.rsplit(".", 1)[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parent, *([base] if base else [])])
            if base == "hydro_iso":  # from hydro_iso import contract / __version__
                out += [(node.lineno, f"hydro_iso.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, base))
    return out


def edge_violations(root: Path = ROOT) -> list[str]:
    stdlib = set(sys.stdlib_module_names)
    bad: list[str] = []
    for path in sorted(root.rglob("*.py")):
        layer = layer_of(path, root)
        assert layer in ALLOWED_EDGES, f"{path}: layer {layer!r} is missing from ALLOWED_EDGES"
        external = ALLOWED_EXTERNAL[layer]
        for line, name in imported_modules(path, root):
            where = f"{path.relative_to(root.parent)}:{line}"
            parts = name.split(".")
            if parts[0] == "hydro_iso":
                target = parts[1] if len(parts) > 1 else "hydro_iso"
                if target.startswith("__"):  # __version__ and the like live in __init__
                    target = "hydro_iso"
                if target not in ALLOWED_EDGES[layer]:
                    bad.append(f"{where}: {layer} imports {name} ({target})")
            elif parts[0] not in stdlib and external is not None and parts[0] not in external:
                bad.append(f"{where}: {layer} imports third-party {parts[0]}")
    return bad


def test_every_import_edge_is_allowed() -> None:
    bad = edge_violations()
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_the_layer_check_sees_a_forbidden_edge(tmp_path: Path) -> None:
    """The walker finds an edge inside a function and a relative one, not only top-level
    imports: a nodes module importing cli lazily and a bag module reaching nodes relatively."""
    pkg = tmp_path / "hydro_iso"
    for sub in ("nodes", "bag", "cli"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "nodes" / "x.py").write_text("def f():\n    from hydro_iso.cli.run import run\n")
    (pkg / "bag" / "y.py").write_text("from ..nodes import x\nimport rclpy\n")
    bad = edge_violations(pkg)
    assert any("nodes imports hydro_iso.cli.run" in b for b in bad), bad
    assert any("bag imports hydro_iso.nodes" in b for b in bad), bad
    assert any("bag imports third-party rclpy" in b for b in bad), bad
    assert len(bad) == 3, bad


def imports_of(path: Path) -> set[str]:
    return {name.split(".")[0] for _, name in imported_modules(path)}


@pytest.mark.parametrize("layer", ["core", "analysis"])
def test_pure_layers_import_only_numpy_scipy_stdlib(layer: str) -> None:
    stdlib = set(sys.stdlib_module_names)
    for path in sorted((ROOT / layer).glob("*.py")):
        allowed = ALLOWED_THIRD_PARTY | {"hydro_iso"}
        if layer == "analysis" and path.name == "plots.py":
            allowed |= {"matplotlib"}
        bad = {m for m in imports_of(path) if m not in stdlib and m not in allowed}
        assert not bad, f"{path.relative_to(ROOT.parent)} imports {sorted(bad)}"
        inner = [line for line in path.read_text().splitlines()
                 if "from hydro_iso." in line or "import hydro_iso." in line]
        for line in inner:
            mod = line.split("hydro_iso.")[1].split()[0].split(".")[0]
            ok = {"core"} if layer == "core" else {"core", "analysis"}
            assert mod in ok, f"{path.name}: '{line.strip()}' reaches up into hydro_iso.{mod}"


def test_offline_commands_do_not_import_rclpy() -> None:
    code = ("import sys; from hydro_iso.cli import main; "
            "main(['simulate', 'quiet', '--json', '--duration', '0.1']); "
            "bad = [m for m in ('rclpy', 'mcap', 'rosbags') if m in sys.modules]; "
            "sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr


def test_every_package_folder_is_a_regular_package() -> None:
    """find_packages() (pip and colcon installs) skips folders without __init__.py."""
    for folder in sorted(p for p in ROOT.rglob("*") if p.is_dir() and p.name != "__pycache__"):
        if any(folder.glob("*.py")):
            assert (folder / "__init__.py").is_file(), f"{folder} has no __init__.py"
