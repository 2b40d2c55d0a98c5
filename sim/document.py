"""A document as a list of blocks, rendered twice: as markdown and as one HTML page.

The report (sim.report) and the sweep's page (sim.sweep.maps) are written with it.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Document:
    """Headings, paragraphs, advice, tables and images, in order (``markdown``, ``html``)."""

    blocks: list[tuple[str, Any]] = field(default_factory=list)
    title: str = "Testbed report"

    def h(self, level: int, text: str, anchor: str = "") -> None:
        """A heading of ``level`` (1: the title), with an HTML anchor when given."""
        self.blocks.append(("h", (level, text, anchor)))

    def p(self, text: str) -> None:
        """A paragraph (markdown's `code`, **bold** and [text](#anchor) links)."""
        self.blocks.append(("p", text))

    def advice(self, text: str) -> None:
        """A paragraph set apart (a blockquote; a framed box in HTML): the diagnosis."""
        self.blocks.append(("advice", text))

    def table(self, head: list[str], rows: list[list[str]]) -> None:
        """A table: its header and its rows of cells."""
        self.blocks.append(("table", (head, rows)))

    def image(self, caption: str, src: str, *, small: bool = False,
              areas: list[tuple[float, float, float, str]] | None = None) -> None:
        """A figure; ``areas`` (x, y, r, text) [px] give its points hover texts (HTML)."""
        self.blocks.append(("img", (caption, src, small, list(areas or ()))))

    def markdown(self) -> str:
        """The document as markdown."""
        out = []
        for kind, b in self.blocks:
            if kind == "h":
                out.append(f"{'#' * b[0]} {b[1]}")
            elif kind == "p":
                out.append(b)
            elif kind == "advice":
                out.append("> " + b)
            elif kind == "table":
                head, rows = b
                lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
                out.append("\n".join(lines))
            elif kind == "img":
                out.append(f"![{b[0]}]({b[1]})")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        """The document as one HTML page titled ``title``."""
        e = html.escape
        out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{e(title)}</title>",
               "<style>body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
               "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
               "padding:2px 6px;font-size:13px;text-align:left}.NO{color:#b00;font-weight:bold}"
               "img{max-width:100%;display:block}figure{display:inline-block;margin:.4em;"
               "width:48%;vertical-align:top}.advice{border-left:4px solid #c60;"
               "background:#fff6ea;padding:.5em .8em;margin:.6em 0}"
               "figcaption{font-size:12px;color:#555;max-width:700px}"
               "figure.small{width:auto}figure.small img{max-width:320px}</style></head><body>"]
        for kind, b in self.blocks:
            if kind == "h":
                anchor = f" id='{e(b[2])}'" if b[2] else ""
                out.append(f"<h{b[0]}{anchor}>{e(b[1])}</h{b[0]}>")
            elif kind == "p":
                out.append(f"<p>{inline_html(b)}</p>")
            elif kind == "advice":
                out.append(f"<div class='advice'>{inline_html(b)}</div>")
            elif kind == "table":
                head, rows = b
                out.append("<table><tr>" + "".join(f"<th>{e(c)}</th>" for c in head) + "</tr>")
                for r in rows:
                    out.append("<tr>" + "".join(
                        f"<td class='{e(c)}'>{inline_html(c)}</td>" for c in r) + "</tr>")
                out.append("</table>")
            elif kind == "img":
                size = " class='small'" if b[2] else ""
                name = f"map{len(out)}"
                usemap = f" usemap='#{name}'" if b[3] else ""
                # An image map's coordinates are the PNG's pixels: no scaling down then.
                style = " style='max-width:none'" if b[3] else ""
                out.append(f"<figure{size}{style}><img src='{e(b[1])}' alt='{e(b[0])}'"
                           f"{usemap}{style}><figcaption>{e(b[0])}</figcaption></figure>")
                if b[3]:
                    out.append(f"<map name='{name}'>" + "".join(
                        f"<area shape='circle' coords='{x:.0f},{y:.0f},{r:.0f}' "
                        f"title='{e(text)}' alt='{e(text)}'>" for x, y, r, text in b[3])
                        + "</map>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def inline_html(text: str) -> str:
    """Escape, then render markdown's `code`, **bold** and [text](#anchor) links."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", t)
    return re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r"<a href='\2'>\1</a>", t)
