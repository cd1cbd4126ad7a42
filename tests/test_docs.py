"""The README and the documentation are true: every shell block runs as written and prints what the page shows,
and the documentation site builds with warnings as errors.

A fenced block marked ``bash`` is a command block: it runs whole (``bash -e``) in a scratch folder that
holds the repository's ``examples/``, ``fault_scenarios/``, ``benchmarks/`` and ``tests/`` (linked) and a
``../shared`` beside it, so relative paths and ``--out out/...`` work as on the page, and a page's blocks run
in order (a later block may use an earlier one's output).  ``pip install`` lines are the installation the
test itself runs under and are skipped, and so is ``python -m pytest`` (the run this test is part of).  A plain fenced block right after a command block is its output:
every line of it must appear in what the commands printed (a line with ``...`` up to the ``...``).
Blocks that show a command's synopsis or need a server are marked ``text``, not ``bash``.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the pages a user reads (benchmarks/README.md describes scripts of several minutes each, run by hand)
PAGES = [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))] if "```bash" in p.read_text()]
LINKED = ("examples", "fault_scenarios", "benchmarks", "tests", "vehicle_models", "docs")


def fenced_blocks(text: str) -> list[tuple[str, str]]:
    """(info string, body) of every fenced code block, in order."""
    out, info, body, inside = [], "", [], False
    for line in text.splitlines():
        fence = re.match(r"^\s*(`{3,})(.*)$", line)
        if fence and not inside:
            inside, info, body = True, fence.group(2).strip(), []
        elif fence and inside and not fence.group(2).strip():
            out.append((info, "\n".join(body)))
            inside = False
        elif inside:
            body.append(line)
    return out


def command_blocks(text: str) -> list[tuple[str, str | None]]:
    """(bash body without pip lines, the output block after it or None)."""
    blocks = fenced_blocks(text)
    out = []
    for i, (info, body) in enumerate(blocks):
        if info != "bash":
            continue
        lines = [re.sub(r"^\s*pip install [^&]*&&\s*", "", ln) for ln in body.splitlines()
                 if not re.match(r"^\s*pip install [^&]*$", ln)]
        lines = [ln for ln in lines if not re.match(r"^\s*python -m pytest\b", ln)]  # this test's own run
        shown = blocks[i + 1][1] if i + 1 < len(blocks) and blocks[i + 1][0] == "" else None
        out.append(("\n".join(lines), shown))
    return out


def _scratch(tmp_path: Path) -> Path:
    work = tmp_path / "work"
    work.mkdir()
    for name in LINKED:
        (work / name).symlink_to(ROOT / name)
    shared = ROOT.parent / "shared"
    if shared.exists():
        (tmp_path / "shared").symlink_to(shared)
    return work


def test_the_block_parser_finds_commands_and_their_output():
    text = "x\n```bash\npip install -e . && diagbench run a.yaml --out out/a\n```\n```\nline one\n```\n" \
           "```text\ndiagbench diagnose --vehicle VEHICLE\n```\n"
    assert command_blocks(text) == [("diagbench run a.yaml --out out/a", "line one")]
    assert command_blocks("```bash\n# tests\npip install -e .[test] && python -m pytest\n```\n") == [("# tests", None)]


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_command_of_the_page_runs_as_written(page, tmp_path):
    blocks = command_blocks(page.read_text())
    work = _scratch(tmp_path)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
               MPLBACKEND="Agg")
    for body, shown in blocks:
        if "../shared" in body and not (ROOT.parent / "shared").is_dir():  # as tests/validation/test_comma2k19_loop
            pytest.skip(f"{page.name}: a block reads ../shared (the real logs), which is not beside this checkout")
        proc = subprocess.run(["bash", "-e", "-c", body], cwd=work, env=env, capture_output=True, text=True)
        printed = proc.stdout + proc.stderr
        assert proc.returncode == 0, f"{page.name}: this block failed ({proc.returncode}):\n{body}\n{printed[-3000:]}"
        if shown is None:
            continue
        said = " ".join(printed.split())
        for line in shown.splitlines():
            want = " ".join(line.split("...")[0].split())
            if want:
                assert want in said, f"{page.name}: the page shows\n  {line}\nbut the block\n{body}\nprinted\n{printed[-3000:]}"


@pytest.mark.slow
def test_the_documentation_site_builds_without_a_warning(tmp_path):
    sphinx = pytest.importorskip("sphinx.cmd.build")
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs, ignore=shutil.ignore_patterns("_api", "_build"))
    code = sphinx.build_main(["-W", "--keep-going", "-q", "-b", "html", str(docs), str(tmp_path / "html")])
    assert code == 0
    assert (tmp_path / "html" / "api.html").exists() and (tmp_path / "html" / "architecture.html").exists()
