"""Headless Chromium for the report's pages: load a probed copy of a page and read back what
the injected probe wrote into the DOM, or take a screenshot. Any network access is refused
(host resolution maps every name to nothing, and a dead proxy), so a page that needs the
network fails here as it would offline."""

from __future__ import annotations

import html
import json
import re
import subprocess
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
OFFLINE = ("--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=127.0.0.1:9",
           "--disable-quic", "--disable-background-networking")  # fmt: skip
# Software WebGL (SwiftShader): --disable-gpu alone still falls back to it, with a console
# deprecation message; asking for it keeps the console clean.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
         "--no-first-run", "--disable-component-update", "--disable-sync",
         "--enable-logging=stderr", "--v=0", *OFFLINE)  # fmt: skip

# Injected at the top of a copy of each page: records script errors, failed resources and
# console errors, then writes them with every image's naturalWidth into the DOM.
PROBE = """<script>
window.__errors = [];
window.addEventListener("error", function (e) {
  var t = e.target || {};
  window.__errors.push("error: " + (e.message || t.src || t.href || "unknown"));
}, true);
window.addEventListener("unhandledrejection", function (e) {
  window.__errors.push("rejection: " + e.reason);
});
["error", "warn"].forEach(function (level) {
  var original = console[level];
  console[level] = function () {
    window.__errors.push("console." + level + ": " + Array.prototype.join.call(arguments, " "));
    original.apply(console, arguments);
  };
});
window.addEventListener("load", function () {
  var images = Array.prototype.map.call(document.images, function (i) {
    return {alt: i.alt, width: i.naturalWidth, viewer: !!i.closest("#viewer")};
  });
  var resources = performance.getEntriesByType("resource").map(function (r) { return r.name; });
  var out = document.createElement("pre");
  out.id = "__probe";
  out.textContent = JSON.stringify({errors: window.__errors, images: images,
                                    resources: resources});
  document.body.appendChild(out);
});
</script>"""

# Drives the 3D viewer after load: renders the plot (Plotly.toImage) at the first frame,
# counts its coloured pixels, moves to the middle frame with the viewer's own show() (what
# the slider calls) and counts the pixels that changed; then clicks a flagged frame's tick.
VIEWER_PROBE = """<script>
window.addEventListener("load", function () {
  var out = {};
  function write() {
    var pre = document.createElement("pre");
    pre.id = "__viewer";
    pre.textContent = JSON.stringify(out);
    document.body.appendChild(pre);
  }
  function pixels(url) {
    return new Promise(function (resolve, reject) {
      var img = new Image();
      img.onload = function () {
        var c = document.createElement("canvas");
        c.width = img.width; c.height = img.height;
        var g = c.getContext("2d", {willReadFrequently: true});
        g.drawImage(img, 0, 0);
        resolve(g.getImageData(0, 0, c.width, c.height).data);
      };
      img.onerror = reject;
      img.src = url;
    });
  }
  function snap(v) {
    return Plotly.toImage(v.plot3d, {format: "png", width: 400, height: 300}).then(pixels);
  }
  var v = window.roofingViewer, first;
  if (!v) { out.error = "no viewer"; write(); return; }
  out.frames = v.frameCount;
  out.canvases = v.plot3d.querySelectorAll("canvas").length;
  v.ready.then(function () { return snap(v); }).then(function (a) {
    first = a;
    var coloured = 0;
    for (var i = 0; i < a.length; i += 4) {
      if (Math.abs(a[i] - a[i + 1]) > 40 || Math.abs(a[i + 1] - a[i + 2]) > 40) coloured++;
    }
    out.pixels = a.length / 4;
    out.coloured_pixels = coloured;
    out.first_label = document.getElementById("viewer-label").textContent;
    return v.show(Math.floor(v.frameCount / 2));
  }).then(function () {
    out.current = v.current();
    out.slider = document.getElementById("viewer-slider").value;
    out.label = document.getElementById("viewer-label").textContent;
    var img = document.getElementById("viewer-video");
    out.video_width = img ? img.naturalWidth : null;
    return snap(v);
  }).then(function (b) {
    var changed = 0;
    for (var i = 0; i < b.length; i += 4) {
      if (b[i] !== first[i] || b[i + 1] !== first[i + 1] || b[i + 2] !== first[i + 2]) changed++;
    }
    out.changed_pixels = changed;
    // a click on a flagged frame's tick of the timeline (plotly's click event, as the mouse
    // would send it) jumps to that frame
    var data = JSON.parse(document.getElementById("viewer-data").textContent);
    if (!data.flagged.length) { write(); return; }
    var k = Math.floor(data.flagged.length / 2);
    out.click_expected = Math.round(data.flagged[k].sample / data.step);
    v.timeline.emit("plotly_click", {points: [{curveNumber: 2, pointIndex: k}]});
    setTimeout(function () { out.click_current = v.current(); write(); }, 500);
  }).catch(function (e) { out.error = String(e); write(); });
});
</script>"""


def _probed_copy(page: Path, probes: tuple[str, ...]) -> Path:
    probed = page.with_name(f".probe_{page.name}")
    probed.write_text(page.read_text().replace("<head>", "<head>\n" + "".join(probes), 1))
    return probed


def _found(pattern: str, dom: str, page: Path, stderr: str) -> dict:
    found = re.search(pattern, dom, re.S)
    assert found, f"the probe did not run in {page}:\n{stderr[-2000:]}"
    return json.loads(html.unescape(found.group(1)))


def open_in_browser(
    browser: Path, page: Path, profile: Path, *, viewer: bool = False, budget_ms: int = 0
) -> dict:
    """Load a probed copy of the page headless; its errors, console lines, image widths and
    resources fetched, and with viewer=True what the viewer probe measured (key "viewer").

    budget_ms: virtual time given to the page's timers and promises after load.
    """
    probes = (PROBE, VIEWER_PROBE) if viewer else (PROBE,)
    probed = _probed_copy(page, probes)
    budget = [f"--virtual-time-budget={budget_ms}"] if budget_ms else []
    cmd = [str(browser), *FLAGS, f"--user-data-dir={profile}", *budget, "--dump-dom",
           probed.as_uri()]  # fmt: skip
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=True)
    finally:
        probed.unlink()
    result = _found(r'<pre id="__probe">(.*?)</pre>', done.stdout, page, done.stderr)
    if viewer:
        result["viewer"] = _found(r'<pre id="__viewer">(.*?)</pre>', done.stdout, page,
                                  done.stderr)  # fmt: skip
    result["console"] = [line for line in done.stderr.splitlines() if ":CONSOLE" in line]
    return result


def screenshot(browser: Path, page: Path, out_png: Path, profile: Path, *, budget_ms: int) -> Path:
    """A 1400 x 1000 px screenshot of the page after budget_ms of virtual time."""
    cmd = [str(browser), *FLAGS, f"--user-data-dir={profile}", "--window-size=1400,1000",
           f"--virtual-time-budget={budget_ms}", f"--screenshot={out_png}",
           page.as_uri()]  # fmt: skip
    subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=True)
    return out_png


def external_references(text: str) -> list[str]:
    """Attributes and CSS urls of a page's markup that point at the network (http, https,
    //host). Inline script bodies are left out: plotly.js holds link texts (attribution
    anchors of map tiles) it never loads here; what scripts fetch, the browser run records."""
    text = re.sub(r"(<script\b[^>]*>).*?</script>", r"\1</script>", text, flags=re.S | re.I)
    pattern = r"""(?:\b(?:src|href|action|poster|data)\s*=\s*["']?|url\(\s*["']?)(?:https?:)?//"""
    return [m.group(0) for m in re.finditer(pattern, text, re.I)]


# Chromium's performance notes on reading a canvas back (plotly.js reads its WebGL canvas for
# picking; Plotly.toImage in the viewer probe), printed at INFO level: not page errors.
READBACK_NOTES = ("GL Driver Message", "Multiple readback operations using getImageData")


def console_problems(result: dict) -> list[str]:
    """The browser console lines of a run other than the readback performance notes."""
    return [c for c in result["console"] if not any(note in c for note in READBACK_NOTES)]
