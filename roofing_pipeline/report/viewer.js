// The trial page's 3D viewer: one plotly.js scatter3d figure whose traces are restyled at each
// frame, a timeline (error per frame, flagged frames: click to jump) and a camera thumbnail.
// Data: the JSON of roofing_pipeline/report/viewer.py (lab frame, mm). Exposes
// window.roofingViewer = {ready, frameCount, show(i), current(), plot3d, timeline} for tests.
(function () {
  "use strict";
  var root = document.getElementById("viewer");
  var data = JSON.parse(document.getElementById("viewer-data").textContent);
  // Packed series (viewer.py _packed): base64 of deflated planar int16 steps from frame to
  // frame, a missing bit mask; back to one array a frame with null where missing.
  function bytesOf(b64) {
    var text = atob(b64), out = new Uint8Array(text.length);
    for (var b = 0; b < text.length; b++) out[b] = text.charCodeAt(b);
    return out;
  }
  function inflate(b64) {
    var stream = new Blob([bytesOf(b64)]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Response(stream).arrayBuffer().then(function (buf) { return new Uint8Array(buf); });
  }
  function unpack(p) {
    return inflate(p.deflate_b64).then(function (planar) {
      var count = p.frames * p.per_frame, missing = bytesOf(p.missing_b64), rows = [];
      var value = new Int16Array(p.per_frame);
      for (var f = 0; f < p.frames; f++) {
        var row = new Array(p.per_frame);
        for (var k = 0; k < p.per_frame; k++) {
          var i = f * p.per_frame + k, step = (planar[i] | (planar[count + i] << 8)) << 16 >> 16;
          value[k] = value[k] + step;  // int16 arithmetic, as the steps were made
          row[k] = (missing[i >> 3] >> (7 - (i & 7))) & 1 ? null : value[k];
        }
        rows.push(row);
      }
      return rows;
    });
  }
  var unpacked = Promise.all([
    unpack(data.keypoints_mm).then(function (rows) { data.keypoints_mm = rows; })
  ].concat(data.markers ? ["measured_mm", "model_mm", "errors_tenth_mm"].map(function (key) {
    return unpack(data.markers[key]).then(function (rows) { data.markers[key] = rows; });
  }) : []));
  var SIDE = {r: "#e69f00", l: "#0072b2", "": "#cc79a7"};
  var SIDE_NAME = {r: "right", l: "left", "": "trunk"};
  var ERR = [["#2e7d32", "error < " + data.guides_mm[0] + " mm"],
             ["#ef8f00", data.guides_mm[0] + "-" + data.guides_mm[1] + " mm"],
             ["#c62828", "error > " + data.guides_mm[1] + " mm (a gross error)"]];
  var n = data.samples.length, current = 0, playing = false;
  var markers = data.markers, video = data.video;

  function el(tag, attrs, parent) {
    var e = document.createElement(tag);
    Object.keys(attrs || {}).forEach(function (k) { e.setAttribute(k, attrs[k]); });
    if (parent) parent.appendChild(e);
    return e;
  }
  var controls = el("div", {"class": "viewer-controls"}, root);
  var play = el("button", {type: "button", id: "viewer-play"}, controls);
  play.textContent = "play";
  var slider = el("input", {type: "range", min: 0, max: n - 1, value: 0, step: 1,
                            id: "viewer-slider", "aria-label": "frame"}, controls);
  var speed = el("select", {id: "viewer-speed", "aria-label": "speed"}, controls);
  [0.1, 0.25, 0.5, 1, 2, 4].forEach(function (s) {
    var o = el("option", {value: s}, speed);
    o.textContent = s + "x";
    if (s === 1) o.selected = true;
  });
  var label = el("span", {"class": "viewer-label", id: "viewer-label"}, controls);
  var panes = el("div", {"class": "viewer-panes"}, root);
  var plot3d = el("div", {"class": "viewer-3d", id: "viewer-3d"}, panes);
  var side = el("div", {"class": "viewer-side"}, panes);
  var camSelect = null, camImage = null, camLabel = null;
  if (video && Object.keys(video.cameras).length) {
    camSelect = el("select", {id: "viewer-camera", "aria-label": "camera"}, side);
    Object.keys(video.cameras).forEach(function (c) { el("option", {value: c}, camSelect).textContent = c; });
    camImage = el("img", {id: "viewer-video", alt: "video frame of the chosen camera"}, side);
    camLabel = el("div", {"class": "note"}, side);
  }
  var timeline = el("div", {"class": "viewer-timeline", id: "viewer-timeline"}, root);

  function point(arr, k) { return [arr[3 * k], arr[3 * k + 1], arr[3 * k + 2]]; }
  function bad(p) { return p[0] === null || p[1] === null || p[2] === null; }
  function Lines() { this.x = []; this.y = []; this.z = []; this.text = []; }
  Lines.prototype.add = function (p, text) {
    this.x.push(p[0]); this.y.push(p[1]); this.z.push(p[2]); this.text.push(text || "");
  };
  Lines.prototype.segment = function (p, q, text) {
    if (bad(p) || bad(q)) return;
    this.add(p, text); this.add(q, text); this.add([null, null, null]);
  };

  // Every trace of frame i, in trace order (see TRACES).
  function frameTraces(i) {
    var kp = data.keypoints_mm[i], out = {segments: new Lines(), keypoints: new Lines()};
    ["r", "l", ""].forEach(function (s) { out["bones" + s] = new Lines(); });
    data.bones.forEach(function (b, k) {
      var p = point(kp, b[0]), q = point(kp, b[1]);
      out.segments.segment(p, q);
      out["bones" + data.bone_sides[k]].segment(p, q);
    });
    data.keypoint_names.forEach(function (name, k) { out.keypoints.add(point(kp, k), name); });
    ["recorded", "filled", "model", "err0", "err1", "err2"].forEach(function (key) { out[key] = new Lines(); });
    if (markers) {
      var meas = markers.measured_mm[i], model = markers.model_mm[i];
      var errs = markers.errors_tenth_mm[i], filled = markers.filled[i];
      markers.names.forEach(function (name, m) {
        var p = point(meas, m), q = point(model, m), e = errs[m];
        var text = name + (e === null ? " (not in the fit)" : ": " + (e / 10).toFixed(1) + " mm");
        var isFilled = filled.charAt(m) === "1";
        if (!bad(p)) out[isFilled ? "filled" : "recorded"].add(p, text + (isFilled ? ", gap-filled" : ""));
        if (!bad(q)) out.model.add(q, "model " + text);
        if (e !== null) {
          var cls = e / 10 > data.guides_mm[1] ? 2 : (e / 10 > data.guides_mm[0] ? 1 : 0);
          out["err" + cls].segment(p, q, text);
        }
      });
    }
    return out;
  }
  var TRACES = [
    ["segments", {mode: "lines", name: "body segments", hoverinfo: "skip",
                  line: {width: 18, color: "#d9d9d9"}}],
    ["bonesr", {mode: "lines", name: "bones, right", line: {width: 6, color: SIDE.r}, hoverinfo: "skip"}],
    ["bonesl", {mode: "lines", name: "bones, left", line: {width: 6, color: SIDE.l}, hoverinfo: "skip"}],
    ["bones", {mode: "lines", name: "bones, trunk", line: {width: 6, color: SIDE[""]}, hoverinfo: "skip"}],
    ["keypoints", {mode: "markers", name: "keypoints", hoverinfo: "text",
                   marker: {size: 5, color: "#222222"}}],
    ["recorded", {mode: "markers", name: "measured markers", hoverinfo: "text",
                  marker: {size: 3, color: "#000000", symbol: "circle"}}],
    ["filled", {mode: "markers", name: "gap-filled markers", hoverinfo: "text",
                marker: {size: 5, color: "#7b1fa2", symbol: "diamond-open"}}],
    ["model", {mode: "markers", name: "model markers", hoverinfo: "text",
               marker: {size: 3, color: "#1565c0", symbol: "x"}}],
    ["err0", {mode: "lines", name: ERR[0][1], line: {width: 4, color: ERR[0][0]}, hoverinfo: "text"}],
    ["err1", {mode: "lines", name: ERR[1][1], line: {width: 4, color: ERR[1][0]}, hoverinfo: "text"}],
    ["err2", {mode: "lines", name: ERR[2][1], line: {width: 5, color: ERR[2][0]}, hoverinfo: "text"}]
  ];
  var indices = TRACES.map(function (_, k) { return k; });

  function initialTraces() {
    var f = frameTraces(0);
    return TRACES.map(function (t) {
      var trace = Object.assign({type: "scatter3d", showlegend: true}, t[1]);
      ["x", "y", "z", "text"].forEach(function (a) { trace[a] = f[t[0]][a]; });
      return trace;
    });
  }
  function restyleOf(i) {
    var f = frameTraces(i), u = {x: [], y: [], z: [], text: []};
    TRACES.forEach(function (t) { ["x", "y", "z", "text"].forEach(function (a) { u[a].push(f[t[0]][a]); }); });
    return u;
  }
  var b = data.bounds_mm, span = b.map(function (r) { return r[1] - r[0]; });
  var big = Math.max.apply(null, span);
  function axis(k, name) {
    return {title: {text: "lab " + name + " (mm)"}, range: b[k], autorange: false};
  }
  var layout = {
    margin: {l: 0, r: 0, t: 10, b: 0}, uirevision: "keep", showlegend: true,
    legend: {x: 0, y: 1, bgcolor: "rgba(255,255,255,0.7)", font: {size: 10}},
    scene: {xaxis: axis(0, "X"), yaxis: axis(1, "Y"), zaxis: axis(2, "Z"),
            aspectmode: "manual",
            aspectratio: {x: span[0] / big * 1.5, y: span[1] / big * 1.5, z: span[2] / big * 1.5},
            camera: {up: {x: 0, y: 0, z: 1}, eye: {x: 1.4, y: -1.4, z: 0.8}}}
  };
  var config = {displaylogo: false, responsive: true};

  function timelineFigure() {
    var t = data.time_s, flagged = data.flagged;
    var top = Math.max(data.guides_mm[1] * 1.2, Math.max.apply(null, data.frame_max_mm.map(function (v) { return v || 0; })));
    var traces = [
      {x: t, y: data.frame_rms_mm, type: "scatter", mode: "lines", name: "RMS (mm)"},
      {x: t, y: data.frame_max_mm, type: "scatter", mode: "lines", name: "max (mm)", line: {color: "#888"}},
      {x: flagged.map(function (f) { return f.t; }), y: flagged.map(function () { return top; }),
       text: flagged.map(function (f) { return "frame " + (f.sample + data.first_frame) + ": " + f.flags; }),
       type: "scatter", mode: "markers", name: "flagged frames (click)", hoverinfo: "text",
       marker: {color: "#c62828", symbol: "line-ns-open", size: 12}}
    ];
    var guide = function (y, color) {
      return {type: "line", xref: "paper", x0: 0, x1: 1, y0: y, y1: y, line: {dash: "dash", width: 1, color: color}};
    };
    var shapes = [guide(data.guides_mm[0], "#ef8f00"), guide(data.guides_mm[1], "#c62828"),
                  {type: "line", yref: "paper", x0: t[0], x1: t[0], y0: 0, y1: 1, line: {width: 2, color: "#000"}}];
    return {traces: traces, layout: {height: 170, margin: {l: 50, r: 10, t: 10, b: 35}, shapes: shapes,
            xaxis: {title: {text: "time (s)"}}, yaxis: {title: {text: "mm"}, rangemode: "tozero"},
            legend: {orientation: "h", y: 1.15}, hovermode: "closest"}};
  }

  function nearestFrame(sample) {
    return Math.max(0, Math.min(n - 1, Math.round(sample / data.step)));
  }
  // The thumbnails are files beside the page: a frame is shown once its picture is decoded.
  function showVideo(i) {
    if (!camSelect) return Promise.resolve();
    var cam = video.cameras[camSelect.value], k = cam.nearest[i];
    camImage.src = cam.images[k];
    camLabel.textContent = camSelect.value + ": video frame " + cam.video_frames[k] +
      ", mocap sample " + cam.samples[k];
    return camImage.decode ? camImage.decode().catch(function () {}) : Promise.resolve();
  }
  function show(i) {
    current = Math.max(0, Math.min(n - 1, i | 0));
    slider.value = current;
    label.textContent = "frame " + (data.samples[current] + data.first_frame) + " (" +
      data.time_s[current].toFixed(2) + " s) " + (current + 1) + "/" + n;
    var t = data.time_s[current];
    return Promise.all([
      showVideo(current),
      Plotly.restyle(plot3d, restyleOf(current), indices),
      Plotly.relayout(timeline, {"shapes[2].x0": t, "shapes[2].x1": t})
    ]);
  }

  var started = 0, startTime = 0;
  function tick() {
    if (!playing) return;
    var elapsed = (performance.now() - started) / 1000 * parseFloat(speed.value);
    var i = nearestFrame((startTime + elapsed) * data.rate_hz);
    if (startTime + elapsed > data.time_s[n - 1]) { i = n - 1; setPlaying(false); }
    show(i).then(function () { window.requestAnimationFrame(tick); });
  }
  function setPlaying(on) {
    playing = on;
    play.textContent = on ? "pause" : "play";
    if (on) {
      if (current >= n - 1) current = 0;
      started = performance.now();
      startTime = data.time_s[current];
      window.requestAnimationFrame(tick);
    }
  }
  speed.addEventListener("change", function () { if (playing) setPlaying(true); });
  play.addEventListener("click", function () { setPlaying(!playing); });
  slider.addEventListener("input", function () { setPlaying(false); show(parseInt(slider.value, 10)); });
  if (camSelect) camSelect.addEventListener("change", function () { showVideo(current); });

  var tl = timelineFigure();
  var ready = unpacked.then(function () {
    return Promise.all([
      Plotly.newPlot(plot3d, initialTraces(), layout, config),
      Plotly.newPlot(timeline, tl.traces, tl.layout, config)
    ]);
  }).then(function () {
    timeline.on("plotly_click", function (ev) {
      if (!ev.points.length) return;
      var p = ev.points[0];
      var sample = p.curveNumber === 2 ? data.flagged[p.pointIndex].sample : data.samples[p.pointIndex];
      setPlaying(false);
      show(nearestFrame(sample));
    });
    return show(0);
  });
  window.roofingViewer = {ready: ready, frameCount: n, show: show, plot3d: plot3d,
                          timeline: timeline, current: function () { return current; }};
})();
