"""README and docs cannot drift: their Python blocks and `clgp` commands run, the outputs they
show match what the commands print, and their registered numbers match a regeneration.

* Python blocks run page by page in one namespace (a page is one session, as a reader types
  it), in a fresh directory; a block introduced by "Save as `NAME.py`" is also written there.
* `clgp` commands of ``bash``/``sh``/plain blocks (and indented command lines) run through
  ``clgp_casadi.cli.main`` with the page's own arguments, in the page's directory, except
  the ones in :data:`SKIPPED` (each with its reason).  A ```` ```text ```` block right after a
  command block is what that command printed: every number in it must match the printed
  one within :data:`OUTPUT_RTOL` (wall times excepted).
* The numbers registered in ``benchmarks/doc_figures.py`` are recomputed and must match the
  page within each figure's stated tolerance (``python -m benchmarks.doc_figures`` prints
  them all and says which drifted).
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

from clgp_casadi.cli import main

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from benchmarks import doc_figures  # noqa: E402

PAGES = ["README.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.md"))]

#: Commands not run, with why (matched as a prefix of the command after `clgp `).
SKIPPED = {
    "reproduce": "the main job (five 30 s cases and six figures); tests/test_reproduction.py and "
                 "test_parallel_reproduce.py run it",
    "campaign": "a sweep of 16 verified runs (examples/campaign.toml) or of the reader's own sweep.toml, on "
                "Dask or a remote scheduler; tests/test_campaign.py runs small campaigns on every executor",
    "codegen chowdhary2010 --out build/c --reference": "a second generation of the same controller (the "
                                                        "first, with --compile, runs)",
}
#: Commands whose page documents a failure: the expected exit status.
EXPECTED_EXIT = {"verify cart_pole": 2, "verify chowdhary2010 --rho -0.5 --no-trajectories": 1}
#: Relative tolerance of a number in a shown output: the runs are deterministic, so the printed
#: digits (3-4 significant) agree to their last digit; 2 % absorbs a last-digit change after a
#: harmless reordering of floating-point sums.
OUTPUT_RTOL = 0.02


@dataclass
class Block:
    lang: str
    body: str
    before: str  # text between the previous block and this one


def blocks(page: str) -> list[Block]:
    """The fenced blocks of a page, with the prose before each."""
    text = (ROOT / page).read_text()
    out, last = [], 0
    for m in re.finditer(r"^```(\w*)[^\n]*\n(.*?)^```", text, re.S | re.M):
        out.append(Block(m.group(1), m.group(2), text[last:m.start()]))
        last = m.end()
    return out


def commands(page: str) -> list[tuple[str, str | None]]:
    """(command after `clgp `, the text block that follows it or None) of a page, in order."""
    found: list[tuple[str, str | None]] = []
    bl = blocks(page)
    for i, b in enumerate(bl):
        if b.lang not in ("", "bash", "sh", "console", "shell"):
            continue
        out = bl[i + 1].body if i + 1 < len(bl) and bl[i + 1].lang == "text" and not bl[i + 1].before.strip() else None
        for line in b.body.splitlines():
            m = re.match(r"^\s*(?:\$\s*)?(?:\.venv/bin/)?clgp\s+(.*)$", line)
            if m:
                found.append((re.split(r"\s+#", m.group(1))[0].strip(), out))
    text = (ROOT / page).read_text()
    for m in re.finditer(r"^    clgp\s+(.*)$", text, re.M):  # indented command lines
        cmd = re.split(r"\s{2,}", m.group(1).strip())[0]  # a second column is a comment or a description
        if not re.search(r"\b[A-Z]{3,}\b|\[|\{", cmd):  # a synopsis (PLANT, [--out DIR], {a,b}) is not a command
            found.append((cmd, None))
    return found


def _python_pages() -> list[pytest.param]:  # type: ignore[valid-type]
    out = []
    for page in PAGES:
        if any(b.lang == "python" for b in blocks(page)):
            out.append(pytest.param(page, id=page))
    return out


@pytest.mark.parametrize("page", _python_pages())
def test_python_blocks_run(page: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, object] = {"__name__": "__doc_page__"}
    for b in blocks(page):
        if b.lang != "python":
            continue
        saved = re.findall(r"Save (?:it )?as `([\w./-]+\.py)`", b.before)
        if saved:
            Path(saved[-1]).write_text(b.body)
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")  # a block's warnings are the reader's to read, not a failure
            exec(compile(b.body, f"{page} block", "exec"), namespace)  # noqa: S102 - the page's own code


def _command_params() -> list[pytest.param]:  # type: ignore[valid-type]
    out, seen = [], set()
    for page in PAGES:
        for cmd, shown in commands(page):
            if (page, cmd) in seen:
                continue
            seen.add((page, cmd))
            skip = next((why for pre, why in SKIPPED.items() if cmd.startswith(pre)), None)
            marks = [pytest.mark.skip(reason=skip)] if skip else []
            out.append(pytest.param(page, cmd, shown, marks=marks, id=f"{page}: clgp {cmd}"))
    return out


def _numbers(text: str) -> list[float]:
    """The numbers of a printed text, without wall times ("wall 0.53 s", "search 0.55 s")."""
    text = re.sub(r"(wall|search|in) [0-9.]+ ?s\b", "", text)
    return [float(v) for v in re.findall(r"(?<![\w.])-?[0-9]+(?:\.[0-9]+)?(?:e-?[0-9]+)?", text)]


def _page_files(page: str, where: Path) -> None:
    """The files the page tells the reader to save (its "Save as `NAME.py`" blocks)."""
    for b in blocks(page):
        for name in re.findall(r"Save (?:it )?as `([\w./-]+\.py)`", b.before)[-1:]:
            (where / name).write_text(b.body)


@pytest.mark.parametrize(("page", "cmd", "shown"), _command_params())
def test_clgp_commands_run(page: str, cmd: str, shown: str | None, tmp_path: Path,
                           monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    _page_files(page, tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            status = main(shlex.split(cmd))
        except SystemExit as exc:  # argparse and the one-line errors exit
            status = int(exc.code or 0)
    printed = capsys.readouterr()
    assert status == EXPECTED_EXIT.get(cmd, 0), printed.err
    if shown is not None:
        _compare_output(shown, printed.out)


def _compare_output(shown: str, printed: str) -> None:
    """Each shown line against the printed line with the same text before its first number (the
    i-th shown line of a text against the i-th printed one: "channel 1: ..", "channel 2: ..");
    a line the page cuts with "..." is compared up to the cut."""
    lines = printed.splitlines()
    seen: dict[str, int] = {}
    for line in shown.splitlines():
        if not line.strip():
            continue
        cut = line.rstrip().endswith("...")
        head = re.split(r"[0-9]", line.rstrip(". ") if cut else line, maxsplit=1)[0]
        match = [p for p in lines if p.startswith(head)]
        i = seen.get(head, 0)
        seen[head] = i + 1
        assert len(match) > i, f"no printed line starts with {head!r} (the {i + 1}th):\n{printed}"
        doc = _numbers(line.rstrip(". ") if cut else line)
        now = _numbers(match[i])
        now = now[: len(doc)] if cut else now
        assert len(doc) == len(now), f"shown {line!r}\nprinted {match[i]!r}"
        bad = [(a, b) for a, b in zip(doc, now) if abs(a - b) > OUTPUT_RTOL * abs(b) + 0.5e-3]
        assert not bad, f"documented vs printed numbers differ: {bad}\nshown {line!r}\nprinted {match[i]!r}"


def test_newcomer_lists_the_bundled_plants() -> None:
    from clgp_casadi import bundled_models

    text = (ROOT / "docs/tutorials/newcomer.md").read_text()
    listed = re.search(r"lists the bundled plants \(([^)]*)\)", text, re.S)
    assert listed is not None
    assert [n.strip() for n in listed.group(1).split(",")] == sorted(bundled_models())


def test_the_command_extraction_sees_every_page() -> None:
    """The extractor finds the commands a reader runs (a regression guard on the regexes)."""
    cmds = {c for p in PAGES for c, _ in commands(p)}
    assert "models" in cmds and "verify cart_pole" in cmds
    assert any(c.startswith("simulate my_plant.py --case e") for c in cmds)
    assert not any("PLANT" in c for c in cmds)


@pytest.mark.parametrize("fig", doc_figures.FIGURES, ids=[f.name for f in doc_figures.FIGURES])
def test_documented_figures_match_a_regeneration(fig: doc_figures.Figure) -> None:
    doc, now, ok = doc_figures.drift(fig)
    assert ok, (f"{fig.page}, {fig.name}: documented {doc}, regenerated {now} (rtol {fig.rtol}); "
                "update the page from `python -m benchmarks.doc_figures`")


def test_every_registered_figure_is_on_its_page() -> None:
    """Cheap: the patterns still find their passages (a reworded page must update the registry)."""
    for fig in doc_figures.FIGURES:
        assert doc_figures.documented(fig), fig.name


if os.environ.get("CLGP_DOC_LIST"):  # pragma: no cover - `CLGP_DOC_LIST=1 pytest tests/test_docs.py -s`
    for p in PAGES:
        print(p, commands(p))
