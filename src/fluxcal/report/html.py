"""A self-contained HTML report: sections of text, tables and figures (embedded as PNG).

The page has no external resources: figures are embedded as base64 PNG data, the style
sheet is inline, and a small inline script marks the page as checked once every figure
has decoded (``<body data-fluxcal-check="ok" ...>``), which the browser test reads.
The same figures are written beside the page as PNG files.
"""

from __future__ import annotations

import base64
import html
import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fluxcal.io.atomic import atomic_write, write_text

__all__ = ["Table", "Figure", "Section", "Report"]


@dataclass
class Table:
    """A table: caption, header and rows of cells (numbers are formatted with ``fmt``)."""

    caption: str
    header: list[str]
    rows: list[list[Any]]
    fmt: str = "{:.4g}"
    note: str = ""

    def cell(self, v: Any) -> str:
        """One cell as HTML: booleans as yes/no, None as a dash, numbers with ``fmt``, dicts as k = v."""
        import numpy as np

        if v is None:
            return "—"
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        if isinstance(v, (float, np.floating)):
            return self.fmt.format(float(v))
        if isinstance(v, dict):
            return "; ".join(f"{html.escape(str(k))} = {self.cell(x)}" for k, x in v.items())
        if isinstance(v, (list, tuple)):
            return ", ".join(self.cell(x) for x in v)
        return html.escape(str(v))


@dataclass
class Figure:
    """A figure: a file stem, a caption and the PNG bytes."""

    name: str
    caption: str
    png: bytes

    @classmethod
    def from_matplotlib(cls, name: str, caption: str, fig: Any, dpi: int = 110) -> Figure:
        """Render a matplotlib Figure to PNG (and close it)."""
        import matplotlib.pyplot as plt

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
        plt.close(fig)
        return cls(name, caption, buf.getvalue())


@dataclass
class Section:
    """A report section: a title, paragraphs (HTML-escaped), tables and figures, in order."""

    title: str
    items: list[Any] = field(default_factory=list)

    def text(self, s: str) -> Section:
        self.items.append(("p", s))
        return self

    def table(self, t: Table) -> Section:
        self.items.append(t)
        return self

    def figure(self, f: Figure) -> Section:
        self.items.append(f)
        return self


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#1b1b1b;line-height:1.45}
h1{border-bottom:2px solid #2a5d8f}h2{color:#2a5d8f;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}caption{text-align:left;font-weight:600;padding:4px 0}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#eef3f8}
td:first-child,th:first-child{text-align:left}
figure{margin:1.5em 0}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:0.9em;color:#444}
.note{font-size:0.85em;color:#555}nav a{margin-right:1em}
"""

_JS = """
window.__fluxcalErrors = [];
window.addEventListener('error', function (e) {
  window.__fluxcalErrors.push(String(e.message || (e.target && e.target.tagName) || e.type));
}, true);
(function () {
  var orig = console.error;
  console.error = function () {
    window.__fluxcalErrors.push(Array.prototype.join.call(arguments, ' '));
    return orig.apply(console, arguments);
  };
})();
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.querySelectorAll('figure img'));
  var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var b = document.body;
  b.setAttribute('data-fluxcal-figures', String(imgs.length));
  b.setAttribute('data-fluxcal-broken', String(bad.length));
  b.setAttribute('data-fluxcal-tables', String(document.querySelectorAll('table').length));
  b.setAttribute('data-fluxcal-errors', String(window.__fluxcalErrors.length));
  var ok = bad.length === 0 && window.__fluxcalErrors.length === 0;
  b.setAttribute('data-fluxcal-check', ok ? 'ok' : 'broken');
});
"""


def _slug(s: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", s.lower()).strip("-") or "section"


@dataclass
class Report:
    """An HTML report made of sections."""

    title: str
    intro: str = ""
    sections: list[Section] = field(default_factory=list)

    def section(self, title: str) -> Section:
        s = Section(title)
        self.sections.append(s)
        return s

    @property
    def figures(self) -> list[Figure]:
        return [it for s in self.sections for it in s.items if isinstance(it, Figure)]

    @property
    def tables(self) -> list[Table]:
        return [it for s in self.sections for it in s.items if isinstance(it, Table)]

    def to_html(self) -> str:
        """The whole page as one string."""
        out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
               f"<title>{html.escape(self.title)}</title>",
               '<meta name="viewport" content="width=device-width, initial-scale=1">',
               f"<style>{_CSS}</style><script>{_JS}</script></head><body>",
               f"<h1>{html.escape(self.title)}</h1>"]
        if self.intro:
            out.append(f"<p>{html.escape(self.intro)}</p>")
        out.append("<nav>" + "".join(f'<a href="#{_slug(s.title)}">{html.escape(s.title)}</a>'
                                     for s in self.sections) + "</nav>")
        for s in self.sections:
            out.append(f'<section id="{_slug(s.title)}"><h2>{html.escape(s.title)}</h2>')
            for it in s.items:
                if isinstance(it, tuple):
                    out.append(f"<p>{html.escape(it[1])}</p>")
                elif isinstance(it, Table):
                    out.append(self._table(it))
                elif isinstance(it, Figure):
                    b64 = base64.b64encode(it.png).decode("ascii")
                    out.append(f'<figure id="fig-{html.escape(it.name)}"><img alt="{html.escape(it.caption)}" '
                               f'src="data:image/png;base64,{b64}"><figcaption>{html.escape(it.caption)}'
                               "</figcaption></figure>")
            out.append("</section>")
        out.append("</body></html>")
        return "\n".join(out)

    @staticmethod
    def _table(t: Table) -> str:
        rows = ["<table>", f"<caption>{html.escape(t.caption)}</caption>",
                "<thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in t.header) + "</tr></thead><tbody>"]
        for r in t.rows:
            rows.append("<tr>" + "".join(f"<td>{t.cell(v)}</td>" for v in r) + "</tr>")
        rows.append("</tbody></table>")
        if t.note:
            rows.append(f'<p class="note">{html.escape(t.note)}</p>')
        return "".join(rows)

    def write(self, out_dir: str | Path, name: str = "report.html") -> Path:
        """Write the page and every figure as ``figures/<name>.png``; returns the page's path."""
        d = Path(out_dir)
        figdir = d / "figures"
        figdir.mkdir(parents=True, exist_ok=True)
        for f in self.figures:
            with atomic_write(figdir / f"{f.name}.png", "wb") as fh:
                fh.write(f.png)
        page = d / name
        write_text(page, self.to_html())
        return page
