"""A report built from blocks (headings, text, tables, figures, target checks), rendered to Markdown and to a
self-contained HTML page with every figure embedded as base64."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Check:
    name: str
    passed: bool | None
    """None: not evaluated (the reason is in ``detail``)."""
    detail: str
    paper: str = ""

    @property
    def mark(self) -> str:
        return "PASS" if self.passed else ("SKIPPED" if self.passed is None else "FAIL")


@dataclass
class Report:
    title: str
    blocks: list[tuple] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(("h", level, text))

    def text(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, header: list[str], rows: list[list]) -> None:
        self.blocks.append(("table", header, [[_fmt(c) for c in r] for r in rows]))

    def figure(self, path: Path, caption: str) -> None:
        self.blocks.append(("fig", Path(path), caption))

    def check(self, name: str, passed: bool | None, detail: str, paper: str = "") -> Check:
        c = Check(name, None if passed is None else bool(passed), detail, paper)
        self.checks.append(c)
        self.blocks.append(("check", c))
        return c

    # -- rendering ----------------------------------------------------------------------------------------------
    def _summary_rows(self) -> list[list[str]]:
        return [[c.mark, c.name, c.detail, c.paper] for c in self.checks]

    def markdown(self) -> str:
        out = [f"# {self.title}", "", "## Targets", ""]
        out += _md_table(["result", "target", "measured", "paper"], self._summary_rows()) + [""]
        for b in self.blocks:
            if b[0] == "h":
                out += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                out += [b[1], ""]
            elif b[0] == "table":
                out += _md_table(b[1], b[2]) + [""]
            elif b[0] == "fig":
                out += [f"![{b[2]}]({b[1].name})", "", f"*{b[2]}*", ""]
            elif b[0] == "check":
                c = b[1]
                out += [f"**{c.mark}** {c.name}: {c.detail}", ""]
        return "\n".join(out)

    def html(self) -> str:
        e = html.escape
        out = [
            "<!DOCTYPE html><html><head><meta charset='utf-8'>",
            f"<title>{e(self.title)}</title><style>",
            "body{font-family:sans-serif;max-width:1000px;margin:2em auto;line-height:1.4}",
            "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;font-size:90%}",
            ".PASS{color:#080;font-weight:bold}.FAIL{color:#b00;font-weight:bold}.SKIPPED{color:#888;font-weight:bold}",
            "img{max-width:100%}figcaption{font-style:italic;font-size:90%}code{background:#f4f4f4}",
            "</style></head><body>",
            f"<h1>{e(self.title)}</h1><h2>Targets</h2>",
            _html_table(["result", "target", "measured", "paper"], self._summary_rows(), mark_col=0),
        ]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{e(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{_inline(b[1])}</p>")
            elif b[0] == "table":
                out.append(_html_table(b[1], b[2]))
            elif b[0] == "fig":
                data = base64.b64encode(b[1].read_bytes()).decode("ascii")
                out.append(f"<figure><img src='data:image/png;base64,{data}' alt='{e(b[2])}'>"
                           f"<figcaption>{e(b[2])}</figcaption></figure>")
            elif b[0] == "check":
                c = b[1]
                out.append(f"<p><span class='{c.mark}'>{c.mark}</span> {e(c.name)}: {e(c.detail)}</p>")
        out.append("</body></html>")
        return "\n".join(out)

    def write(self, directory: Path) -> tuple[Path, Path]:
        md, ht = Path(directory) / "report.md", Path(directory) / "report.html"
        md.write_text(self.markdown())
        ht.write_text(self.html())
        return md, ht


def _fmt(c) -> str:
    if isinstance(c, float):
        return f"{c:.4g}"
    return str(c)


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    cell = lambda c: str(c).replace("|", "/")  # a pipe would split the cell
    out = ["| " + " | ".join(map(cell, header)) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(map(cell, r)) + " |" for r in rows]
    return out


def _inline(text: str) -> str:
    # `code` spans only; everything else escaped
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def _html_table(header: list[str], rows: list[list[str]], mark_col: int | None = None) -> str:
    e = html.escape
    out = ["<table><tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr>"]
    for r in rows:
        cells = []
        for i, c in enumerate(r):
            cls = f" class='{c}'" if i == mark_col else ""
            cells.append(f"<td{cls}>{_inline(str(c))}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "".join(out)
