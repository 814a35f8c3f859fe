"""plotly.js, written once per report folder and loaded by its pages (no CDN: pages open
offline, also from a copied folder, since they name it by a relative path)."""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

from roofing_pipeline.atomic import atomic_path


@cache
def plotly_js() -> str:
    """The minified plotly.js bundle shipped inside the plotly package (about 4.8 MB)."""
    from plotly.offline import get_plotlyjs  # plotly's import is slow: only when a page needs it

    return get_plotlyjs()


@cache
def plotly_file_name() -> str:
    """The bundle's file name, with plotly.js's version: pages of two versions never mix."""
    from plotly.offline import get_plotlyjs_version

    return f"plotly-{get_plotlyjs_version()}.min.js"


def write_plotly(folder: Path) -> Path:
    """The bundle in `folder` (written atomically unless already there, byte for byte)."""
    path = Path(folder) / plotly_file_name()
    data = plotly_js().encode("utf-8")
    if path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data:
        return path
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


@cache
def _plots_js() -> str:
    """plots.js (package data), read once per process: a report folder has a page a trial."""
    return resources.files(__package__).joinpath("plots.js").read_text(encoding="utf-8")


def plotly_head(src: str) -> str:
    """The <script> elements a page's <head> carries: plotly.js at `src` (relative URL) and
    plots.js, which draws each figure."""
    return f'<script src="{src}" charset="utf-8"></script>\n<script>{_plots_js()}</script>\n'
