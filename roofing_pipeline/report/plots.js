// Draws one interactive figure of a report page (report/interactive.py writes its parts).
// The figure's spec is the JSON in <script id="IDENT-spec">; to keep pages small, traces
// share their x arrays: a trace whose x is a number takes the spec's xs[x].
function rpDrawPlot(ident) {
  var spec = JSON.parse(document.getElementById(ident + "-spec").textContent);
  spec.data.forEach(function (trace) {
    if (typeof trace.x === "number") trace.x = spec.xs[trace.x];
  });
  Plotly.newPlot(ident, spec.data, spec.layout, { displaylogo: false, responsive: true });
}
