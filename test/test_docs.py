"""The documentation keeps up with the code: the parameter tables are the schema's, and every
relative link of the README and of docs/ points at a file and a heading that exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hydro_iso.config import PACKAGE_ROOT, PARAMETER_DOCS_COMMAND
from hydro_iso.core.params import parameters_markdown

DOCS = PACKAGE_ROOT / "docs"
PAGES = [PACKAGE_ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def anchors(path: Path) -> set[str]:
    """GitHub's anchors of the headings of a markdown file."""
    out = set()
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            out.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return out


def test_parameter_tables_are_generated_from_the_schema() -> None:
    on_disk = (DOCS / "parameters.md").read_text()
    assert on_disk == parameters_markdown(PARAMETER_DOCS_COMMAND), (
        f"docs/parameters.md differs from the schema; regenerate it with {PARAMETER_DOCS_COMMAND}")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page: Path) -> None:
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue  # http(s), mailto
        file, _, anchor = target.partition("#")
        path = (page.parent / file).resolve() if file else page
        assert path.exists(), f"{page.name}: link to {target} (no such file)"
        if anchor and path.suffix == ".md":
            assert anchor in anchors(path), f"{page.name}: link to {target} (no such heading)"


def test_readme_starts_with_the_two_commands() -> None:
    text = (PACKAGE_ROOT / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    assert blocks[:2] == ["bash run.sh demo\n", "bash run.sh test\n"]
    assert text.index("bash run.sh demo") < text.index("\n## ")


def test_readme_topic_table_qos_is_the_code_s() -> None:
    """The QoS column of the README's topic contract states the profiles of nodes/qos.py
    (a /clock depth of 100 there while the code has 1000 was one of issue 12's drifts)."""
    from hydro_iso.nodes import qos

    sample = (qos.sample_qos(), qos.sample_qos())  # (writer, the loop's readers)
    profiles = {"/ground/imu": sample, "/joint_states": sample,
                "/valve/commands": (qos.command_qos(), None), "/actuator/pressure_a": sample,
                "/sim/ground": sample, "/sim/machine": sample, "/machine/imu": sample,
                "/diagnostics": (qos.diagnostics_qos(), None), "/clock": (qos.clock_qos(), None)}
    text = (PACKAGE_ROOT / "README.md").read_text()
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        topic = re.match(r"`(/[\w/]+)`", cells[0]) if line.startswith("| `/") else None
        if topic:
            rows[topic.group(1)] = cells[-1]
    for topic, (profile, reader) in profiles.items():
        stated = rows[topic]
        depth = f"{profile.history.name} {profile.depth}"
        if reader is not None and reader.depth != profile.depth:
            depth += f" (writer) / {reader.depth} (loop readers)"
        expected = [profile.reliability.name, depth, profile.durability.name]
        assert stated.split(", ") == expected[:len(stated.split(", "))], (topic, stated, expected)
        assert len(stated.split(", ")) >= 2, (topic, stated)


def test_readme_command_table_lists_every_subcommand() -> None:
    from hydro_iso.cli import COMMANDS

    text = (PACKAGE_ROOT / "README.md").read_text()
    start = text.index("\n## Commands")
    section = text[start:text.index("\n## ", start + 1)]
    listed = re.findall(r"^\| `([a-z]+)", section, flags=re.M)
    assert sorted(listed) == sorted(COMMANDS), (sorted(listed), sorted(COMMANDS))
