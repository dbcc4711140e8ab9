"""Render a report in headless Chromium and read back what the page shows.

Used by the report test and by ``fluxcal report --check``.  Chromium (Debian's
``chromium`` package) runs with a fresh profile and no network; console messages are
collected from its log and the page's own check attributes from the dumped DOM.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["find_chromium", "BrowserCheck", "check_in_browser", "export_pdf"]

_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
          "--disable-background-networking", "--disable-component-update", "--disable-sync",
          "--disable-dev-shm-usage", "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000"]


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    for name in (os.environ.get("FLUXCAL_CHROMIUM", ""), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@dataclass(frozen=True)
class BrowserCheck:
    """What Chromium saw: the page's check attributes, console errors and a screenshot path.

    ``overview_rows`` and ``provenance_rows`` count the rows of the pass/fail overview and of the
    provenance tables as rendered (-1 when the page set no attribute).
    """

    check: str
    figures: int
    broken: int
    tables: int
    console_errors: list[str]
    screenshot: Path | None
    dom: str
    overview_rows: int = -1
    provenance_rows: int = -1


def _run(cmd: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)


def check_in_browser(page: str | Path, screenshot: str | Path | None = None, timeout: float = 90.0,
                     chromium: str | None = None) -> BrowserCheck:
    """Load ``page`` in headless Chromium, dump the DOM after load, optionally screenshot it.

    Raises
    ------
    FileNotFoundError
        No Chromium is installed.
    """
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("no chromium executable found")
    url = Path(page).resolve().as_uri()
    with tempfile.TemporaryDirectory(prefix="fluxcal-chromium-") as prof:
        base = [exe, *_FLAGS, f"--user-data-dir={prof}"]
        res = _run([*base, "--dump-dom", url], timeout)
        shot = None
        if screenshot is not None:
            shot = Path(screenshot).resolve()
            _run([*base, f"--screenshot={shot}", "--window-size=1280,2400", "--hide-scrollbars", url], timeout)
            if not shot.exists():
                shot = None
    dom = res.stdout
    console = [ln for ln in res.stderr.splitlines()
               if "CONSOLE" in ln and re.search(r"Uncaught|error|net::ERR|Failed to load", ln, re.I)]

    def attr(name: str) -> str:
        m = re.search(rf'data-fluxcal-{name}="([^"]*)"', dom)
        return m.group(1) if m else ""

    def num(name: str) -> int:
        v = attr(name)
        return int(v) if v.isdigit() else -1

    page_errors = num("errors")
    if page_errors > 0:
        console.append(f"the page recorded {page_errors} error(s) through window.onerror/console.error")
    return BrowserCheck(check=attr("check"), figures=num("figures"), broken=num("broken"), tables=num("tables"),
                        console_errors=console, screenshot=shot, dom=dom, overview_rows=num("overview"),
                        provenance_rows=num("provenance"))


def export_pdf(page: str | Path, pdf: str | Path, timeout: float = 120.0, chromium: str | None = None) -> Path:
    """Print ``page`` to ``pdf`` with headless Chromium (A4, the page's print style sheet, no header/footer).

    Raises
    ------
    FileNotFoundError
        No Chromium is installed.
    RuntimeError
        Chromium wrote no PDF.
    """
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("no chromium executable found")
    out = Path(pdf).resolve()
    with tempfile.TemporaryDirectory(prefix="fluxcal-chromium-") as prof:
        res = _run([exe, *_FLAGS, f"--user-data-dir={prof}", "--no-pdf-header-footer", f"--print-to-pdf={out}",
                    Path(page).resolve().as_uri()], timeout)
    if not out.is_file() or out.stat().st_size == 0:
        raise RuntimeError(f"chromium wrote no PDF: {res.stderr.strip()[-300:]}")
    return out
