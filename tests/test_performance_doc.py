"""docs/performance.md is benchmarks/performance.md.in filled from benchmarks/results.json: the
committed page and the results cannot drift, and a figure whose key is missing fails loudly.
"""
from __future__ import annotations

import copy
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from benchmarks import report  # noqa: E402
from benchmarks.report_render import FIGURES, NOT_MEASURED, ReportError  # noqa: E402

RESULTS = json.loads(report.RESULTS.read_text())
TEMPLATE = report.TEMPLATE.read_text()


def test_committed_page_is_the_regeneration(capsys: pytest.CaptureFixture[str]) -> None:
    assert report.main(["--check"]) == 0, capsys.readouterr().err


def test_check_fails_on_a_typed_edit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    page = tmp_path / "performance.md"
    page.write_text(report.PAGE.read_text().replace("| 2 |", "| 3 |", 1))  # one hand-edited cell
    assert page.read_text() != report.PAGE.read_text()
    assert report.main(["--check", "--out", str(page)]) == 1
    assert "differs" in capsys.readouterr().err
    assert report.main(["--out", str(page)]) == 0 and report.main(["--check", "--out", str(page)]) == 0


def test_every_field_is_a_figure_and_every_figure_is_used() -> None:
    fields = set(report.FIELD.findall(TEMPLATE))
    assert fields == set(FIGURES), (fields ^ set(FIGURES))


def test_template_holds_no_measured_figure() -> None:
    # the prose names settings (N = 100, 1 kHz, -O2, the paper's GP data every 0.1 s), never a
    # measurement: outside the fields no decimal number but that period, no size or duration
    prose = report.FIELD.sub("", TEMPLATE)
    assert set(re.findall(r"\b\d+\.\d+\b[^\n]{0,2}", prose)) <= {"0.1 s"}
    assert not re.findall(r"\b\d+\s*(?:ms|us|ns|MiB|KB|GFLOP/s)\b", prose)


@pytest.mark.parametrize(("path", "figure"), [
    (("sections", "gp", "fit", "rows", 0, "clgp_ms"), "gp_fit_table"),
    (("sections", "whole", "times_s", "baseline"), "whole_table"),
    (("sections", "mcu", "rows", 0, "flash"), "mcu_table"),
    (("sections", "loop", "compile"), "loop_table"),
    (("sections", "user_loop", "targets"), "targets"),
])
def test_a_missing_key_fails_loudly_with_its_path(path: tuple[str | int, ...], figure: str) -> None:
    broken = copy.deepcopy(RESULTS)
    node = broken
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    with pytest.raises(ReportError) as info:
        report.render(broken, TEMPLATE)
    dotted = "results.json." + ".".join(str(k) for k in path).replace(".0.", "[0].")
    assert info.value.path == dotted, (info.value.path, dotted, figure)


def test_a_missing_key_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    broken = copy.deepcopy(RESULTS)
    del broken["sections"]["gp"]["fit"]["rows"][1]["ratio"]
    path = tmp_path / "results.json"
    path.write_text(json.dumps(broken))
    assert report.main(["--results", str(path), "--out", str(tmp_path / "p.md")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "results.json.sections.gp.fit.rows[1].ratio" in err, err
    assert not (tmp_path / "p.md").exists()


def test_an_unknown_field_fails_loudly() -> None:
    with pytest.raises(ReportError, match="no_such_figure"):
        report.render(RESULTS, TEMPLATE + "\n{{no_such_figure}}\n")


def test_an_absent_section_is_not_measured_not_an_error() -> None:
    trimmed = copy.deepcopy(RESULTS)
    del trimmed["sections"]["gp"]
    page = report.render(trimmed, TEMPLATE)
    gp = page.split("## 2. Gaussian-process fit")[1].split("## 3.")[0]
    assert gp.count(NOT_MEASURED) == 4  # fit, profile, prediction, window: each says so
    assert "| gp | " + NOT_MEASURED + " |" in page  # its targets, too


def test_tables_are_the_rows_of_results_json() -> None:
    page = report.render(RESULTS, TEMPLATE)
    s = RESULTS["sections"]
    # the whole job's ratios of the minima and the medians, recomputed here from every repeat
    t = s["whole"]["times_s"]
    med = sorted(t["baseline"])[1] / sorted(t["clgp"])[1]  # three repeats: the middle one
    assert f"| `run_cases()` | {min(t['clgp']):.3g} s | {sorted(t['clgp'])[1]:.3g} s | " \
           f"{min(t['baseline']) / min(t['clgp']):.3g}x | {med:.3g}x |" in page
    # one row per mcu build and per GP fit, in the file's order
    assert page.count("| Cortex-M") == len(s["mcu"]["rows"])
    fit_rows = [line for line in page.splitlines() if re.match(r"^\| \d+ \| (noisy|noise-free) \|", line)]
    assert [int(line.split("|")[1]) for line in fit_rows] == [r["N"] for r in s["gp"]["fit"]["rows"]]
    # every target of every recorded section appears with its verdict
    for name, sec in s.items():
        for tg in sec.get("targets", []):
            assert f"| {name} | {tg['target'].replace('e-04', 'e-4')} |" in page, tg["target"]
