"""The HTML report is self-contained and renders in a real browser."""

from __future__ import annotations

import os
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pytest

from fluxcal.report.browser import check_in_browser, find_chromium
from fluxcal.report.html import Figure, Report, Table


def _small_report() -> Report:
    r = Report("fluxcal test report", "A report with two tables and two figures.")
    for k in range(2):
        s = r.section(f"Part {k}")
        s.text("Some <text> & more")
        s.table(Table(f"Table {k}", ["quantity", "ours", "paper"], [["A_x", 0.009171, 0.00917], ["flag", True, None]]))
        fig, ax = plt.subplots(figsize=(3, 2))
        ax.plot([0, 1], [k, 1 - k])
        s.figure(Figure.from_matplotlib(f"fig{k}", f"Figure {k}", fig))
    return r


def test_report_is_self_contained_and_escaped(tmp_path):
    page = _small_report().write(tmp_path)
    text = page.read_text()
    assert not re.search(r'(src|href)="(https?:|//)', text)
    assert text.count("data:image/png;base64,") == 2
    assert "&lt;text&gt; &amp; more" in text
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["fig0.png", "fig1.png"]
    assert "<td>yes</td>" in text and "<td>—</td>" in text


def require_chromium() -> str:
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("CI=true but no chromium is installed: .ci/run must install Debian's chromium")
        pytest.skip("headless Chromium (Debian package 'chromium') is not installed")
    return exe


@pytest.mark.browser
def test_report_renders_in_chromium(tmp_path, artifacts_dir):
    require_chromium()
    page = _small_report().write(tmp_path)
    res = check_in_browser(page, artifacts_dir / "test-report-small.png")
    assert res.check == "ok", res.dom[:500]
    assert (res.figures, res.broken, res.tables) == (2, 0, 2)
    assert res.console_errors == []
    assert res.screenshot is not None and res.screenshot.stat().st_size > 1000


@pytest.mark.browser
def test_browser_check_detects_errors(tmp_path):
    require_chromium()
    r = _small_report()
    page = r.write(tmp_path)
    bad = page.read_text().replace("</body>", "<script>undefined_function_call();</script>"
                                   '<figure><img src="missing.png"></figure></body>')
    page.write_text(bad)
    res = check_in_browser(page)
    assert res.check == "broken" and res.broken == 1
    assert res.console_errors


@pytest.mark.browser
def test_report_prints_to_pdf(tmp_path):
    """The PDF export: Chromium prints the page (figures embedded) to a PDF of at least one page."""
    require_chromium()
    from fluxcal.report.browser import export_pdf

    page = _small_report().write(tmp_path)
    pdf = export_pdf(page, tmp_path / "report.pdf").read_bytes()
    assert pdf.startswith(b"%PDF-") and pdf.count(b"/Type /Page") >= 2   # the page tree and at least one page
    assert len(pdf) > 5000                                                 # the two figures are in it
