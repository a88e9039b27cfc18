"""The report page: one HTML file, every image inlined as base64 PNG, no script or style from outside,
so it opens offline and can be mailed as one file. A small inline script counts the images that
loaded and writes the count on the page (and on <body data-figures-loaded>) for people and tests."""
from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .figures import Figure

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1150px; color: #222; }
h1 { border-bottom: 2px solid #444; } h2 { margin-top: 2em; border-bottom: 1px solid #bbb; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; max-width: 900px; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.8em 0; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.status { background: #f3f3f3; padding: 0.5em 1em; } .fail { color: #b00; font-weight: bold; }
.note { font-size: 0.9em; color: #555; }
"""

SCRIPT = """
window.addEventListener('load', function () {
  var images = document.querySelectorAll('img.figure');
  var loaded = 0;
  images.forEach(function (img) { if (img.complete && img.naturalWidth > 0) { loaded += 1; } });
  document.body.setAttribute('data-figures-loaded', String(loaded));
  document.body.setAttribute('data-figures-total', String(images.length));
  var status = document.getElementById('figure-status');
  status.textContent = loaded + ' of ' + images.length + ' figures loaded';
  if (loaded !== images.length) { status.className = 'fail'; }
});
"""


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return f"{v:.4g}"
    return html.escape(str(v))


def table_html(frame: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    body = "".join("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in row) + "</tr>"
                   for row in frame.itertuples(index=False))
    return f"<div style=\"overflow-x: auto\"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"


@dataclass
class Section:
    title: str
    intro: str = ""
    parts: list[str] = field(default_factory=list)  # HTML fragments in order


def figure_html(figure: Figure, folder: Path) -> str:
    data = base64.b64encode(figure.path(folder).read_bytes()).decode("ascii")
    return (f'<figure id="{figure.name}"><img class="figure" alt="{html.escape(figure.title)}" '
            f'src="data:image/png;base64,{data}"><figcaption><b>{html.escape(figure.title)}.</b> '
            f"{html.escape(figure.caption)} <span class=note>({figure.name}.png)</span></figcaption></figure>")


def page_html(title: str, summary_lines: list[str], sections: list[Section]) -> str:
    body = [f"<h1>{html.escape(title)}</h1>", '<p class="status" id="figure-status">figures not counted '
            "(the page's script did not run)</p>", "<ul>" + "".join(f"<li>{line}</li>" for line in summary_lines)
            + "</ul>"]
    body.append("<p>Contents: " + " · ".join(f'<a href="#s{i}">{html.escape(s.title)}</a>'
                                             for i, s in enumerate(sections)) + "</p>")
    for i, s in enumerate(sections):
        body.append(f'<h2 id="s{i}">{html.escape(s.title)}</h2>')
        if s.intro:
            body.append(f"<p>{s.intro}</p>")
        body.extend(s.parts)
    return ("<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style><script>{SCRIPT}</script></head>"
            f"<body>{''.join(body)}</body></html>")
