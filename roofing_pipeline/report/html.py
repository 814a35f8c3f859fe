"""HTML building blocks of the report pages: self-contained (inline CSS, base64 PNG images)."""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Sequence

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1400px;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.pass { color: #fff; background: #2e7d32; padding: 0.1em 0.5em; border-radius: 3px; }
.fail { color: #fff; background: #c62828; padding: 0.1em 0.5em; border-radius: 3px; }
.note { color: #666; font-size: 0.9em; }
figure { margin: 0.5em 0 1.5em; } figure img { max-width: 100%; height: auto; }
figcaption { color: #555; font-size: 0.9em; }
.views { display: flex; flex-wrap: wrap; gap: 0.5em; }
.views figure { margin: 0; }
nav a { margin-right: 1em; }
.viewer-controls { display: flex; gap: 0.6em; align-items: center; margin: 0.3em 0; }
.viewer-controls input[type=range] { flex: 1; }
.viewer-label { font-variant-numeric: tabular-nums; min-width: 16em; }
.viewer-panes { display: flex; flex-wrap: wrap; gap: 0.5em; }
.viewer-3d { flex: 1 1 640px; height: 560px; border: 1px solid #ddd; }
.viewer-side { flex: 0 0 330px; } .viewer-side img { width: 100%; height: auto; display: block; }
"""


def esc(value: object) -> str:
    """Text escaped for HTML (attributes included)."""
    return html.escape(str(value), quote=True)


def badge(passed: bool) -> str:
    return '<span class="pass">PASS</span>' if passed else '<span class="fail">FAIL</span>'


JPEG_MAGIC = b"\xff\xd8\xff"


def data_uri(image_bytes: bytes) -> str:
    """A data: URI of a PNG or a JPEG (told apart by its first bytes)."""
    kind = "jpeg" if image_bytes.startswith(JPEG_MAGIC) else "png"
    return f"data:image/{kind};base64," + base64.b64encode(image_bytes).decode("ascii")


def image(image_bytes: bytes, *, alt: str, caption: str = "", element_id: str = "") -> str:
    """A <figure> with the PNG or JPEG embedded as base64 and an optional caption."""
    ident = f' id="{esc(element_id)}"' if element_id else ""
    cap = f"<figcaption>{esc(caption)}</figcaption>" if caption else ""
    return f'<figure{ident}><img src="{data_uri(image_bytes)}" alt="{esc(alt)}">{cap}</figure>'


class Markup(str):
    """A string that is already HTML (not escaped again by table cells)."""


def cell(value: object) -> str:
    """A table cell: numbers right-aligned; markup given as Markup stays unescaped."""
    if isinstance(value, Markup):
        return f"<td>{value}</td>"
    if isinstance(value, int | float) and not isinstance(value, bool):
        return f'<td class="num">{esc(value)}</td>'
    return f"<td>{esc(value)}</td>"


def table(headers: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(cell(v) for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def section(title: str, body: str, *, element_id: str) -> str:
    return f'<section id="{esc(element_id)}"><h2>{esc(title)}</h2>{body}</section>'


def paragraph(text: str, *, css: str = "") -> str:
    cls = f' class="{esc(css)}"' if css else ""
    return f"<p{cls}>{esc(text)}</p>"


def page(title: str, body: str, *, head: str = "") -> str:
    """A complete HTML5 document with the report stylesheet inline; head: extra <head> markup
    (inline scripts the body needs first)."""
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        '<link rel="icon" href="data:,">\n'
        f"<title>{esc(title)}</title>\n<style>{CSS}</style>\n{head}</head>\n<body>\n"
        f"{body}\n</body>\n</html>\n"
    )


def mm(value_m: float | None, digits: int = 1) -> str:
    """Metres shown as millimetres ("n/a" for None or NaN)."""
    if value_m is None or value_m != value_m:
        return "n/a"
    return f"{value_m * 1000:.{digits}f}"
