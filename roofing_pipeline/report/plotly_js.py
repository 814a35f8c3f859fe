"""plotly.js, inlined once in each page that draws with it (no CDN: pages open offline)."""

from __future__ import annotations

from functools import cache


@cache
def plotly_js() -> str:
    """The minified plotly.js bundle shipped inside the plotly package (about 4.8 MB)."""
    from plotly.offline import get_plotlyjs  # plotly's import is slow: only when a page needs it

    return get_plotlyjs()


def plotly_head() -> str:
    """The <script> element a page's <head> carries for plotly.js."""
    return f"<script>{plotly_js()}</script>\n"
