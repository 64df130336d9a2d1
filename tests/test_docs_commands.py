"""Every `ebdt` command shown in the README and in `ebdt --help` runs.

The commands are read from the README's ```bash blocks and from the help's examples, then
run in a fresh process in a folder holding the demo data under the file names they use
(the synthetic creature written as `source/rest.obj`, `source/frame_*.obj`,
`target/rest.obj`, `examples/`, `source/markers.txt`, and as the USD stage `walk.usd`).
A command naming a Dask scheduler address is pointed at a real LocalCluster.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from ebdt_tools import TOOLS, require_module

from ebdt.nodes import io, synthetic

pytestmark = pytest.mark.slow  # end-to-end runs: env C (the lowest versions) leaves them to env A

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FRAMES = 6


def readme_commands() -> list[str]:
    """The lines of the README's bash blocks that call ``ebdt``."""
    commands, inside = [], False
    for line in README.read_text().splitlines():
        if line.startswith("```"):
            inside = line.strip() == "```bash"
            continue
        if inside and line.strip().startswith("ebdt "):
            commands.append(line.strip())
        elif inside and " && ebdt " in line:  # the quick start: install && ebdt demo
            commands.append("ebdt " + line.split(" && ebdt ", 1)[1].strip())
    return commands


def help_commands() -> list[str]:
    """The examples of ``ebdt --help``."""
    text = subprocess.run(
        [sys.executable, "-m", "ebdt.runner.cli", "--help"], capture_output=True, text=True
    ).stdout
    examples = text.split("examples:", 1)[1].split("exit status:", 1)[0]
    return [line.strip() for line in examples.splitlines() if line.startswith("  ebdt ")]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A folder with the demo data under every file name the examples use."""
    folder = tmp_path_factory.mktemp("docs")
    creature = synthetic.creature(frames=FRAMES, resolution=1)
    faces = creature.source_ref.faces
    for reference, frames in (("source/rest.obj", "source/frame_"), ("s0.obj", "anim/frame_")):
        io.write_mesh(folder / reference, creature.source_ref)
        for n in creature.source:
            io.write_obj(folder / f"{frames}{n:03d}.obj", creature.source[n], faces)
    io.write_mesh(folder / "target" / "rest.obj", creature.target)
    io.write_mesh(folder / "t0.obj", creature.target)
    if "walk.usd" in README.read_text() and TOOLS["usd"].missing() is None:  # a USD source
        from ebdt.nodes.io.usd import write_usd

        write_usd(folder / "source" / "walk.usd", creature.source, creature.source_ref)
    for n in creature.examples:
        io.write_obj(folder / "examples" / f"frame_{n:03d}.obj", creature.examples[n], faces)
    step = max(1, len(creature.target.vertices) // 12)
    markers = [f"{v} {v}" for v in range(0, len(creature.target.vertices), step)]
    (folder / "source" / "markers.txt").write_text("\n".join(markers) + "\n")
    return folder


@pytest.fixture(scope="module")
def scheduler_address():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address


COMMANDS = [("README", c) for c in readme_commands()] + [("--help", c) for c in help_commands()]


def test_the_docs_show_commands():
    assert len(readme_commands()) >= 8 and len(help_commands()) >= 5


@pytest.mark.parametrize(("where", "command"), COMMANDS, ids=[c for _, c in COMMANDS])
def test_command_runs(where, command, workspace, request):
    if "--format usd" in command or ".usd" in command:
        require_module("pxr", "usd")  # usd-core: skip without it, fail where required
    if "cat-lion" in command:
        request.getfixturevalue("sumner")  # Sumner's data: skip locally, fail in CI
    if "--scheduler" in command:
        address = request.getfixturevalue("scheduler_address")
        command = re.sub(r"--scheduler \S+", f"--scheduler {address}", command)
    arguments = shlex.split(command, comments=True)[1:]
    environment = dict(os.environ)
    environment.pop("EBDT_DEBUG", None)
    result = subprocess.run(
        [sys.executable, "-m", "ebdt.runner.cli", *arguments],
        cwd=workspace,
        env=environment,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0 or (
        arguments[0] == "validate" and result.returncode == 2 and "not set" in result.stderr
    ), f"{where}: {command}\n{result.stderr[-3000:]}"


def test_the_readme_plugin_adds_a_blend_variant(tmp_path):
    """The README's plugin module registers a blend that swaps in with one --set."""
    text = README.read_text()
    start = text.index("# myblend.py\n")
    (tmp_path / "myblend.py").write_text(text[start : text.index("```", start)])
    environment = dict(os.environ, PYTHONPATH=str(tmp_path), EBDT_PLUGINS="myblend")
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "ebdt.runner.cli",
            "run",
            "demo",
            "--set",
            "blend.node=blend.half",
            "--set",
            "creature.params.frames=6",
            "--no-cache",
            "-q",
            "--out",
            "o",
        ],
        cwd=tmp_path,
        env=environment,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "o" / "metrics-ebdt.json").is_file()
