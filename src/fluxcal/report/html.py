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
import os
import re
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any

from fluxcal.io.atomic import atomic_write, write_text

__all__ = ["Badge", "Table", "Figure", "Section", "Report", "drop_empty_columns"]


@dataclass(frozen=True)
class Badge:
    """A coloured status word in a table cell: ``kind`` is ``pass``, ``fail`` or ``unresolved``."""

    text: str
    kind: str


@dataclass
class Table:
    """A table: caption, header and rows of cells.

    Numbers are formatted with ``fmt`` when given, else to four significant digits in
    ``× 10ⁿ`` form outside 0.001-1e5 (:func:`~fluxcal.report.numbers.number`); a negative zero
    prints without its sign.  A path cell (:class:`pathlib.PurePath`) prints relative to the folder
    the page is written to (:meth:`Report.write`), so every path of a report is relative to it.
    """

    caption: str
    header: list[str]
    rows: list[list[Any]]
    fmt: str | None = None
    note: str = ""

    def cell(self, v: Any, base: str | os.PathLike[str] | None = None) -> str:
        """One cell as HTML: booleans as yes/no, None as a dash, numbers with ``fmt``, dicts as k = v,
        paths relative to ``base`` (the page's folder; None: as given)."""
        import numpy as np

        if v is None:
            return "—"
        if isinstance(v, PurePath):
            return html.escape(_relative(v, base))
        if isinstance(v, Badge):
            return f'<span class="badge {html.escape(v.kind)}">{html.escape(v.text)}</span>'
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        if isinstance(v, (float, np.floating)):
            from fluxcal.report.numbers import number

            text = _strip_zeros(number(float(v))) if self.fmt is None else self.fmt.format(float(v))
            return text[1:] if _NEG_ZERO.fullmatch(text) else text
        if isinstance(v, dict):
            return "; ".join(f"{_prose(str(k))} = {self.cell(x, base)}" for k, x in v.items())
        if isinstance(v, (list, tuple)):
            return ", ".join(self.cell(x, base) for x in v)
        return _prose(str(v))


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
    anchor: str = ""

    def text(self, s: str, css_class: str = "") -> Section:
        """Add a paragraph (escaped); ``css_class`` styles it (``summary``, ``note``)."""
        self.items.append(("p", s, css_class) if css_class else ("p", s))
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
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:top}th{background:#eef3f8}
td.num{text-align:right;white-space:nowrap}
figure{margin:1.5em 0}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:0.9em;color:#444}
.note{font-size:0.85em;color:#555}nav a{margin-right:1em}
.badge{display:inline-block;padding:0 0.5em;border-radius:3px;font-weight:600;font-size:0.85em}
.badge.pass{background:#d8f0d8;color:#185c18}.badge.fail{background:#f8d4d4;color:#8a1010}
.badge.unresolved{background:#fbeec8;color:#6b4e00}
#provenance td{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:0.85em;text-align:left}
.summary{font-weight:600}
@media print{body{max-width:none;margin:0}nav{display:none}figure,table{page-break-inside:avoid}}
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
  b.setAttribute('data-fluxcal-overview', String(document.querySelectorAll('#overview tbody tr').length));
  b.setAttribute('data-fluxcal-provenance', String(document.querySelectorAll('#provenance tbody tr').length));
  var ok = bad.length === 0 && window.__fluxcalErrors.length === 0;
  b.setAttribute('data-fluxcal-check', ok ? 'ok' : 'broken');
});
"""


_NEG_ZERO = re.compile(r"[-+−]0(\.0*)?")
_NUMERIC = re.compile(r"\(?[+\-−]?[0-9.]")


def _strip_zeros(text: str) -> str:
    """``17.00`` -> ``17``, ``0.07690`` -> ``0.0769``, ``2.010 × 10⁻⁴`` -> ``2.01 × 10⁻⁴`` (no false precision)."""
    head, sep, tail = text.partition(" × ")
    if "." in head:
        head = head.rstrip("0").rstrip(".")
    return head + sep + tail


def _num_cell(v: Any) -> bool:
    import numpy as np

    if isinstance(v, (bool, np.bool_)):
        return False
    if isinstance(v, (int, float, np.integer, np.floating)):
        return True
    if not isinstance(v, str) or not _NUMERIC.match(v):
        return False
    first, _, rest = v.replace("−", "-").replace("\u00a0", " ").partition(" ")
    try:  # a number, possibly followed by its unit or power of ten ("0.0142 deg", "1.46 × 10⁻⁵"), not a sentence
        float(first)
    except ValueError:
        return "±" in v
    return rest == "" or rest.startswith("× 10") or (len(rest) <= 5 and " " not in rest)


def _relative(p: PurePath, base: str | os.PathLike[str] | None) -> str:
    """``p`` relative to the folder ``base`` (both resolved; POSIX separators), or as given without one."""
    if base is None:
        return p.as_posix()
    return Path(os.path.relpath(Path(p).resolve(), Path(base).resolve())).as_posix()


_CODE = re.compile(r"`([^`\n]+)`")


def _prose(text: str) -> str:
    """Escaped text with ``name`` spans as <code>: Markdown backticks never reach the page."""
    return _CODE.sub(r"<code>\1</code>", html.escape(text)).replace("`", "")


def _plain(text: str) -> str:
    """Escaped text without backticks (for attributes and the title, where no markup goes)."""
    return html.escape(text.replace("`", ""))


def _slug(s: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", s.lower()).strip("-") or "section"


@dataclass
class Report:
    """An HTML report made of sections."""

    title: str
    intro: str = ""
    sections: list[Section] = field(default_factory=list)

    def section(self, title: str, anchor: str = "") -> Section:
        """A new section at the end of the page (``anchor``: its id, default from the title)."""
        s = Section(title, anchor=anchor)
        self.sections.append(s)
        return s

    @property
    def figures(self) -> list[Figure]:
        return [it for s in self.sections for it in s.items if isinstance(it, Figure)]

    @property
    def tables(self) -> list[Table]:
        return [it for s in self.sections for it in s.items if isinstance(it, Table)]

    def to_html(self, base: str | os.PathLike[str] | None = None) -> str:
        """The whole page as one string (path cells relative to the folder ``base``, the page's own)."""
        out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
               f"<title>{_plain(self.title)}</title>",
               '<meta name="viewport" content="width=device-width, initial-scale=1">',
               f"<style>{_CSS}</style><script>{_JS}</script></head><body>",
               f"<h1>{_prose(self.title)}</h1>"]
        if self.intro:
            out.append(f"<p>{_prose(self.intro)}</p>")
        out.append("<nav>" + "".join(f'<a href="#{s.anchor or _slug(s.title)}">{_plain(s.title)}</a>'
                                     for s in self.sections) + "</nav>")
        for s in self.sections:
            out.append(f'<section id="{s.anchor or _slug(s.title)}"><h2>{_prose(s.title)}</h2>')
            for it in s.items:
                if isinstance(it, tuple):
                    cls = f' class="{it[2]}"' if len(it) > 2 else ""
                    out.append(f"<p{cls}>{_prose(it[1])}</p>")
                elif isinstance(it, Table):
                    out.append(self._table(it, base))
                elif isinstance(it, Figure):
                    b64 = base64.b64encode(it.png).decode("ascii")
                    out.append(f'<figure id="fig-{html.escape(it.name)}"><img alt="{_plain(it.caption)}" '
                               f'src="data:image/png;base64,{b64}"><figcaption>{_prose(it.caption)}'
                               "</figcaption></figure>")
            out.append("</section>")
        out.append("</body></html>")
        return "\n".join(out)

    @staticmethod
    def _table(t: Table, base: str | os.PathLike[str] | None = None) -> str:
        rows = ["<table>", f"<caption>{_prose(t.caption)}</caption>",
                "<thead><tr>" + "".join(f"<th>{_prose(h)}</th>" for h in t.header) + "</tr></thead><tbody>"]
        for r in t.rows:
            rows.append("<tr>" + "".join(f'<td class="num">{t.cell(v, base)}</td>' if j and _num_cell(v) else
                                         f"<td>{t.cell(v, base)}</td>" for j, v in enumerate(r)) + "</tr>")
        rows.append("</tbody></table>")
        if t.note:
            rows.append(f'<p class="note">{_prose(t.note)}</p>')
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
        write_text(page, self.to_html(base=d))
        return page


def drop_empty_columns(t: Table) -> Table:
    """The table without the columns whose every cell is None (never the first column)."""
    keep = [j for j in range(len(t.header)) if j == 0 or any(j < len(r) and r[j] is not None for r in t.rows)]
    return Table(t.caption, [t.header[j] for j in keep], [[r[j] for j in keep if j < len(r)] for r in t.rows],
                 fmt=t.fmt, note=t.note)
