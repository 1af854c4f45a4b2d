"""The loop nodes stay thin: they never write into the objects they hold (core units, the
hold, the pairing), they call them (issue 12: ``step.cmdgen.filter.reset()``,
``step.cmdgen.last_v = 0.0`` in a node let ``simulate`` miss the node's fault behaviour)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hydro_iso.nodes

LOOP_NODES = ("plant.py", "controller.py", "ground_emulator.py")


def writes_into_held_objects(source: str) -> list[str]:
    """``self.a.b = ...`` (or ``+=``, or deeper) assignments in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        else:
            continue
        for target in targets:
            for t in target.elts if isinstance(target, ast.Tuple) else [target]:
                base = t
                while isinstance(base, ast.Attribute | ast.Subscript):
                    base = base.value
                if (isinstance(t, ast.Attribute) and isinstance(t.value, ast.Attribute)
                        and isinstance(base, ast.Name) and base.id == "self"):
                    found.append(f"line {node.lineno}: {ast.unparse(t)}")
    return found


def test_the_check_finds_the_writes_it_is_for() -> None:
    src = ("class N:\n  def f(self):\n    self.step.cmdgen.last_v = 0.0\n"
           "    self.hold.run_start_ns = 1\n    self.core.counts.lost += 1\n"
           "    self.k = 0\n    msg.header.stamp = 0\n    self.pub.publish(x)\n")
    assert writes_into_held_objects(src) == [
        "line 3: self.step.cmdgen.last_v", "line 4: self.hold.run_start_ns",
        "line 5: self.core.counts.lost"]


@pytest.mark.parametrize("name", LOOP_NODES)
def test_loop_nodes_call_their_units_and_never_write_into_them(name: str) -> None:
    path = Path(hydro_iso.nodes.__file__).parent / name
    assert writes_into_held_objects(path.read_text()) == []
