"""The docs check: every concrete `coop-manip` command in the README and docs/*.md (fenced
blocks; not the synopses, whose FILE, DIR and [options] are placeholders) runs and exits 0,
and docs/results.md's table of figures against the paper is what tools/paper_table.py prints.

Durations are cut short, as this file says and as the docs allow (`--set`): `run` and a
scenario's `render` get sim.duration=0.5, renders a small frame at a low rate, so that the
check fits the suite. Commands that name a file the docs leave to the reader (`my.toml`)
get a minimal one; runs the docs call long (the 36-run `sweep-n` and its plot) are skipped,
by name, below."""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PREFIXES = ("coop-manip", ".venv/bin/coop-manip")
LONG = ("examples/sweep-n.toml", "runs/sweeps/sweep-n")  # minutes of runs: not in the suite
SHORT = ["--set", "sim.duration=0.5"]
SMALL_RENDER = ["--fps", "4", "--size", "64x48"]
# a synopsis' words: [optional], (a | b), FILE.mcap, SPEC.toml, DIR, KEY=VALUE
SYNOPSIS = re.compile(r"^[\[(|]|^[A-Z][A-Z_]*(\.\w+)?[\])]?(\.\.\.)?$|^KEY=")


def _commands() -> list[tuple[str, str]]:
    """(file, command) for every concrete coop-manip command of the docs' fenced blocks."""
    found = []
    for path in DOCS:
        for block in re.findall(r"```[a-z]*\n(.*?)```", path.read_text(), re.S):
            text = block.replace("\\\n", " ")  # continuation lines
            for line in text.splitlines():
                line = line.strip().removeprefix("$ ")
                if not line or line.split()[0] not in PREFIXES:
                    continue  # not a command of ours (Python, TOML, output)
                words = shlex.split(line, comments=True)
                if len(words) < 2:
                    continue
                if any(SYNOPSIS.match(w) for w in words[1:]):
                    continue  # a synopsis: placeholders and alternatives
                if "|" in line.split("#")[0] or any(long in line for long in LONG):
                    continue
                if "--hold" in words:
                    continue  # serves until Ctrl-C: tests/test_live.py runs it
                found.append((path.name, shlex.join(words[1:])))
    return found


COMMANDS = _commands()


def test_the_docs_have_commands_to_check() -> None:
    assert len(COMMANDS) >= 15 and {f for f, _ in COMMANDS} >= {"README.md", "cli.md"}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A folder laid out as the docs assume: the examples, a first log at runs/cb-ants.mcap
    and a `my.toml`."""
    work = tmp_path_factory.mktemp("docs")
    shutil.copytree(ROOT / "examples", work / "examples")
    (work / "my.toml").write_text('base = "cb-ants"\n')
    done = _coop(work, ["run", "cb-ants", "--out", "runs/cb-ants.mcap", "--force", *SHORT])
    assert done.returncode == 0, done.stderr
    return work


def _can_render() -> bool:
    from coop_manip.view import render

    chosen = os.environ.get("MUJOCO_GL", "").strip()
    return bool(chosen) or any(render._probe_backend(b) for b in render.BACKENDS)


def _coop(work: Path, args: list[str]) -> subprocess.CompletedProcess:
    env = os.environ | {"COOP_MANIP_DEBUG": "0"}
    command = [sys.executable, "-m", "coop_manip", *args]
    return subprocess.run(command, cwd=work, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(("doc", "command"), COMMANDS, ids=[c for _, c in COMMANDS])
def test_a_documented_command_runs(workdir: Path, doc: str, command: str) -> None:
    args = shlex.split(command)
    args = [a.replace("/data/", "runs/data/") for a in args]  # the docs' own folder
    if args[0] == "run" or (args[0] == "render" and not args[1].endswith(".mcap")):
        args += SHORT
    if args[0] == "run" and "--live" in args:
        args += ["--port", "0"]  # a free port: nothing else may be listening on 8765
    if args[0] == "run" and "--out" in args and "--force" not in args:
        args.append("--force")  # the docs' outputs may exist from an earlier command
    if args[0] == "render":
        if not _can_render():
            pytest.skip("no offscreen OpenGL here (tests/test_render.py says so too)")
        args += [*SMALL_RENDER, "--force"]
    done = _coop(workdir, args)
    assert done.returncode == 0, (doc, command, done.stderr)
    assert "Traceback" not in done.stderr


def test_the_results_paper_table_is_the_tools_output() -> None:
    """docs/results.md's "Measured against the paper" table is tools/paper_table.py's output
    between its markers (the one source of those numbers; `--write docs/results.md` renews it),
    not hand-copied text: run again here, the tool prints the same table."""
    spec = importlib.util.spec_from_file_location("paper_table", ROOT / "tools/paper_table.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    text = (ROOT / "docs" / "results.md").read_text()
    start, end = text.index(tool.BEGIN) + len(tool.BEGIN), text.index(tool.END)
    assert text[start:end].strip() == tool.measured_table()
