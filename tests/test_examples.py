"""Every worked example runs: the ops' declared examples (which end each command's ``--help``
and fill its docs page) and every fenced ``sh`` block of README.md and docs/**/*.md.

A block is run when its info string is ``sh``; each line is a command (``\\`` continues a
line, ``#`` starts a comment, a leading ``$ `` is dropped). Show commands the suite cannot
run on one machine (a Dask cluster, a clone) in a ``console`` or ``text`` block instead.
``bakery ...`` lines run in this process (one start-up and one kernel load for the whole
set); ``make`` and a few file commands run in a shell with the venv's ``bakery`` first on
PATH; the set-up lines in :data:`SETUP` (installing, running the suite) are the steps this
suite itself stands on and are not run. Anything else fails, naming the file and line.

Everything runs with the root of a temporary copy of the project as the working folder
(``recipes/`` copied), so nothing is written into the checkout. After a command, every file
it names with ``-o``/``--output``, ``--map NAME=FILE`` or a parameter that writes a further
file (``--coverage``, ``--sh``, ``--report``, ...) must exist; one whose op writes a family
instead (cube faces ``OUT_px.ext``, mips) must have its family, a folder (``--html``) files
in it. An example reading a file under ``out/`` that another example writes runs that
example first.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from bakery.cli import main
from bakery.registry import OPS

ROOT = Path(__file__).resolve().parents[1]

#: Set-up lines shown to users and not run here: the suite runs inside what they make.
SETUP = ("python -m pip", "pip ", "python -m pytest", "pytest", "git clone", "python -m venv",
         "source ", ". ", "mkdocs", ".ci/run")
#: Commands run in a shell (the venv's ``bin`` first on PATH, so ``make`` finds ``bakery``).
SHELL = ("make", "ls", "cat", "mkdir", "cp", "touch", "rm")

#: Options whose value is a file the command writes.
WRITES = {"-o", "--output", "--report", "--depfile", "--html", "--cache"} | {
    p.flag for op in OPS.values() for p in op.params if p.writes}


@dataclass(frozen=True)
class Snippet:
    """Commands run in order: ``where`` names their source (an op's example, file:line)."""

    where: str
    commands: tuple[str, ...]


def op_snippets() -> list[Snippet]:
    return [Snippet(f"{op.name} example {i}", (e.command,))
            for op in OPS.values() for i, e in enumerate(op.examples, 1)]


_FENCE = re.compile(r"^ {0,3}(`{3,}|~{3,})\s*([^\s`{]*)")


def sh_blocks(path: Path) -> list[Snippet]:
    """The fenced blocks of the Markdown file ``path`` whose info string is ``sh``."""
    rel = path.relative_to(ROOT).as_posix()
    blocks: list[Snippet] = []
    fence, start, lines = None, 0, []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        match = _FENCE.match(line)
        if fence is None:
            if match:
                fence, start, lines = match.group(1), number, []
                info = match.group(2)
                runs = info == "sh"
            continue
        if match and match.group(1)[0] == fence[0] and len(match.group(1)) >= len(fence) \
                and not line.strip().strip(fence[0]):
            if runs:
                blocks.append(Snippet(f"{rel}:{start}", tuple(_commands(lines))))
            fence = None
            continue
        lines.append(line)
    return blocks


def _commands(lines: list[str]) -> list[str]:
    out, pending = [], ""
    for line in lines:
        text = line.strip()
        if not pending and (not text or text.startswith("#")):
            continue
        if not pending and text.startswith("$ "):
            text = text[2:]
        if text.endswith("\\"):
            pending += text[:-1] + " "
            continue
        out.append(pending + text)
        pending = ""
    if pending:
        out.append(pending.strip())
    return out


def _same(command: str) -> str:
    return " ".join(shlex.split(command, comments=True))


def doc_snippets() -> list[Snippet]:
    """The ``sh`` blocks of the manual, less the lines that are an op's declared example
    (the pages generated from the declarations show them; they run as the op's examples)."""
    declared = {_same(e.command) for op in OPS.values() for e in op.examples}
    pages = [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))
    blocks = [block for page in pages if page.is_file() for block in sh_blocks(page)]
    kept = [Snippet(b.where, tuple(c for c in b.commands if _same(c) not in declared))
            for b in blocks]
    return [b for b in kept if b.commands]


SNIPPETS = op_snippets() + doc_snippets()


def written(command: str) -> list[str]:
    """The files ``command`` names as what it writes."""
    words = shlex.split(command, comments=True)
    out = []
    for i, word in enumerate(words):
        flag, eq, value = word.partition("=")
        if flag in WRITES:
            out.append(value if eq else words[i + 1] if i + 1 < len(words) else "")
        elif word == "--map" and i + 1 < len(words) and "=" in words[i + 1]:
            out.append(words[i + 1].partition("=")[2])
    return [path for path in out if path]


def _producers() -> dict[str, Snippet]:
    found: dict[str, Snippet] = {}
    for snippet in SNIPPETS:
        for command in snippet.commands:
            for path in written(command):
                found.setdefault(path, snippet)
    return found


PRODUCERS = _producers()


def family(path: Path) -> list[Path]:
    """``path`` and the files its op writes in its place or beside it: cube faces
    ``OUT_px.ext`` ... and mip levels ``OUT_mip1.ext`` (:func:`bakery.values.cube_files`);
    for a folder (``--html DIR``), the files in it."""
    if path.is_dir():
        return [f for f in path.rglob("*") if f.is_file()]
    pattern = re.compile(re.escape(path.stem) + r"(_(px|nx|py|ny|pz|nz))?(_mip\d+)?"
                         + re.escape(path.suffix))
    found = path.parent.glob(f"{path.stem[:1]}*{path.suffix}") if path.parent.is_dir() else ()
    return [f for f in found if pattern.fullmatch(f.name) and f.is_file()]


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A copy of what the examples read: ``recipes/`` (demo inputs, recipes, goldens)."""
    root = tmp_path_factory.mktemp("project")
    shutil.copytree(ROOT / "recipes", root / "recipes",
                    ignore=shutil.ignore_patterns("out", ".*.bakery-state.json*", "__pycache__"))
    return root


def _run_line(command: str, cwd: Path, where: str, capsys) -> Path:
    """Run one command of a snippet in ``cwd``; the working folder after it (``cd``)."""
    words = shlex.split(command, comments=True)
    if not words:
        return cwd
    if words[0] == "cd" and len(words) == 2 and (cwd / words[1]).is_dir():
        return cwd / words[1]
    if any(command.startswith(prefix) for prefix in SETUP) or words[0] == "cd":
        return cwd
    for path in written(command):
        for old in family(cwd / path):
            old.unlink()               # what this command writes must come from it
    if (words[0] == "bakery" and not re.search(r"[|;&<>]", command)
            and os.environ.get("BAKERY_WORKER") != "on"):   # on: run by the suite's worker
        os.chdir(cwd)
        capsys.readouterr()
        try:
            main(words[1:])
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        captured = capsys.readouterr()
        output = captured.out + captured.err
    elif words[0] in SHELL or words[0] == "bakery":
        env = dict(os.environ, PATH=os.pathsep.join([str(Path(sys.executable).parent),
                                                     os.environ.get("PATH", "")]))
        res = subprocess.run(command, shell=True, cwd=cwd, env=env, capture_output=True,
                             text=True, timeout=900, check=False)
        code, output = res.returncode, res.stdout + res.stderr
    else:
        pytest.fail(f"{where}: '{words[0]}' is not a command the suite runs ({command}); show "
                    "commands that cannot run here in a ```console block")
    assert code == 0, f"{where}: `{command}` exited {code}:\n{output}"
    for path in written(command):
        assert family(cwd / path), \
            f"{where}: `{command}` exited 0 but wrote no {path}:\n{output}"
    return cwd


def run_snippet(snippet: Snippet, project: Path, capsys, running: tuple = ()) -> None:
    """Run ``snippet`` in ``project``, first each snippet writing a file it reads that is
    not there."""
    own = {path for command in snippet.commands for path in written(command)}
    for command in snippet.commands:
        for word in shlex.split(command, comments=True):
            value = word.partition("=")[2] if "=" in word else word
            producer = PRODUCERS.get(value)
            if producer and producer != snippet and value not in own and \
                    producer not in running and not family(project / value):
                run_snippet(producer, project, capsys, running + (snippet,))
    cwd = project
    for command in snippet.commands:
        cwd = _run_line(command, cwd, snippet.where, capsys)


@pytest.mark.parametrize("snippet", SNIPPETS, ids=[s.where for s in SNIPPETS])
def test_example_runs(snippet, project, capsys, monkeypatch):
    monkeypatch.chdir(project)      # restored afterwards; _run_line changes into project
    run_snippet(snippet, project, capsys)


def test_every_op_has_examples():
    """2-4 per op, each a ``bakery`` command of the op's own command, writing under out/."""
    for op in OPS.values():
        assert 2 <= len(op.examples) <= 4, op.name
        for example in op.examples:
            words = shlex.split(example.command)
            assert words[:2] == ["bakery", op.command or op.name], example.command
            assert written(example.command) and all(
                p.startswith("out/") for p in written(example.command)), example.command
            assert example.makes.endswith(".") and example.makes[:1].isupper(), example.makes


def test_help_ends_with_the_examples(run_cli):
    for command in {op.command or op.name for op in OPS.values()}:
        res = run_cli(command, "--help")
        assert res.code == 0, res.err
        text = res.out.split("Examples:", 1)[1]
        for op in (o for o in OPS.values() if (o.command or o.name) == command):
            for example in op.examples:
                assert example.command in text, (command, example.command)
                assert " ".join(example.makes.split()[:4]) in " ".join(text.split())


def test_collector_reads_fenced_sh_blocks(tmp_path, monkeypatch):
    page = tmp_path / "docs" / "page.md"
    page.parent.mkdir()
    page.write_text("text\n\n```sh\n$ bakery brdf -o out/a.exr \\\n    --size 8  # small\n"
                    "# a comment\n\nbakery brdf -o out/b.exr\n```\n\n```console\n"
                    "dask scheduler\n```\n\n````sh\n```\nmake -C recipes\n````\n",
                    encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    blocks = sh_blocks(page)
    assert [b.where for b in blocks] == ["docs/page.md:3", "docs/page.md:15"]
    assert blocks[0].commands == ("bakery brdf -o out/a.exr  --size 8  # small",
                                  "bakery brdf -o out/b.exr")
    assert blocks[1].commands == ("```", "make -C recipes")
    assert written(blocks[0].commands[0]) == ["out/a.exr"]
    assert written("bakery transfer a b -o n.png --map ao=ao.png --map normal "
                   "--coverage=c.png") == ["n.png", "ao.png", "c.png"]


def test_every_other_command_ends_its_help_with_its_examples(run_cli):
    from bakery.registry.examples import COMMAND_EXAMPLES

    for name, examples in COMMAND_EXAMPLES.items():
        out = run_cli(name, "--help").out
        assert "Examples:" in out, name
        for example in examples:
            assert example.command in out, (name, example.command)
