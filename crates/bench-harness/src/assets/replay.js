// pds-bench replay page: draws the recorded decision at the slider's step in every panel.
// Plain JavaScript, no external resources. `#selftest` steps through every step and reports
// what was drawn into <pre id="selftest"> and the title; `#step=K` opens at step K.
(function () {
  "use strict";
  var errors = [];
  window.addEventListener("error", function (e) { errors.push(String(e.message || e)); });
  var consoleError = console.error;
  console.error = function () {
    errors.push(Array.prototype.join.call(arguments, " "));
    consoleError.apply(console, arguments);
  };
  var NS = "http://www.w3.org/2000/svg";
  var data = JSON.parse(document.getElementById("replay-data").textContent);
  var F = data.frame;
  var UNIT = data.unit || "mm";
  var LEN = UNIT === "mm" ? 0 : 2; // decimals of a step length
  var slider = document.getElementById("step");
  var stepno = document.getElementById("stepno");
  var info = document.getElementById("info");
  var playButton = document.getElementById("play");
  var panels = data.panels.map(function (p) {
    var section = document.querySelector('section.panel[data-method="' + p.method + '"]');
    return {
      data: p,
      svg: section.querySelector("svg.map"),
      dyn: section.querySelector("g.dyn"),
      status: section.querySelector(".status"),
      values: section.querySelector(".values")
    };
  });
  var steps = Math.max.apply(null, panels.map(function (p) { return p.data.steps.length; }).concat([1]));
  slider.max = String(steps - 1);

  var zoomSelect = document.getElementById("zoom");
  var zoom = 1;
  // Zoom: the view follows the estimate; sizes on screen stay the same.
  function frameView(panel, e) {
    var w = F.w / zoom, h = F.h / zoom;
    var x = zoom === 1 ? 0 : px(e[0]) - w / 2, y = zoom === 1 ? 0 : py(e[1]) - h / 2;
    panel.svg.setAttribute("viewBox", fmt(x, 1) + " " + fmt(y, 1) + " " + fmt(w, 1) + " " + fmt(h, 1));
    panel.svg.style.setProperty("--z", String(zoom));
  }
  function px(x) { return (x - F.x0) * F.s; }
  function py(y) { return (F.y1 - y) * F.s; }
  function el(name, attrs, parent) {
    var e = document.createElementNS(NS, name);
    for (var k in attrs) { if (Object.prototype.hasOwnProperty.call(attrs, k)) { e.setAttribute(k, attrs[k]); } }
    parent.appendChild(e);
    return e;
  }
  function fmt(v, d) { return Number(v).toFixed(d); }
  function weights(cloud) {
    var n = cloud.xy.length / 2;
    if (cloud.w) { return cloud.w; }
    var w = [];
    for (var i = 0; i < n; i++) { w.push(1 / n); }
    return w;
  }
  function mean(cloud) {
    var w = weights(cloud), mx = 0, my = 0, s = 0;
    for (var i = 0; i < w.length; i++) { mx += w[i] * cloud.xy[2 * i]; my += w[i] * cloud.xy[2 * i + 1]; s += w[i]; }
    return [mx / s, my / s];
  }
  // Circle area proportional to weight: r = scale * sqrt(w), clamped.
  function circles(g, cloud, cls, scale, rmin, rmax, what, style) {
    var w = weights(cloud);
    for (var i = 0; i < w.length; i++) {
      var x = cloud.xy[2 * i], y = cloud.xy[2 * i + 1];
      var r = Math.min(rmax, Math.max(rmin, scale * Math.sqrt(w[i]))) / zoom;
      var c = el("circle", { "class": cls, cx: fmt(px(x), 1), cy: fmt(py(y), 1), r: fmt(r, 2),
        "data-x": x, "data-y": y, "data-w": w[i], "data-what": what }, g);
      if (style) { c.setAttribute("style", style); }
    }
    return w.length;
  }
  function ellipse(g, gauss) {
    // 2-sigma ellipse of the xy covariance.
    var a = gauss.cov[0], b = gauss.cov[1], c = gauss.cov[2];
    var t = (a + c) / 2, d = Math.sqrt(Math.max(0, (a - c) * (a - c) / 4 + b * b));
    var l1 = t + d, l2 = Math.max(0, t - d);
    var angle = 0.5 * Math.atan2(2 * b, a - c) * 180 / Math.PI;
    el("ellipse", { "class": "gauss", cx: fmt(px(gauss.mean[0]), 1), cy: fmt(py(gauss.mean[1]), 1),
      rx: fmt(2 * Math.sqrt(l1) * F.s, 2), ry: fmt(2 * Math.sqrt(l2) * F.s, 2),
      transform: "rotate(" + fmt(-angle, 2) + " " + fmt(px(gauss.mean[0]), 1) + " " + fmt(py(gauss.mean[1]), 1) + ")",
      "data-x": gauss.mean[0], "data-y": gauss.mean[1], "data-w": 1, "data-what": "EKF mean (2-sigma ellipse)" }, g);
  }
  // An input by the system's axes (label and unit of each number; radians shown in degrees),
  // bare numbers without them.
  function inputLabel(u, axes) {
    return u.map(function (v, i) {
      var a = axes && axes[i];
      if (!a) { return fmt(v, 3); }
      if (a.unit === "rad") { return fmt(v * 180 / Math.PI, 1) + "\u00b0"; }
      return fmt(v, a.unit === UNIT ? LEN : 3) + (a.unit ? " " + a.unit : "");
    }).join(", ");
  }

  function drawPanel(panel, k) {
    var p = panel.data;
    var g = panel.dyn;
    while (g.firstChild) { g.removeChild(g.firstChild); }
    if (p.steps.length === 0) { panel.status.textContent = "no decisions recorded"; return 0; }
    var ended = k >= p.steps.length;
    var s = p.steps[Math.min(k, p.steps.length - 1)];
    var drawn = 0;
    if (s.particles) { drawn = circles(g, s.particles, "particle", 20, 0.7, 5, "particle"); }
    if (s.gaussian) { ellipse(g, s.gaussian); }
    // The plan: mean trajectory and each depth's mixture.
    var path = [mean(s.root)];
    for (var d = 0; d < s.depths.length; d++) {
      var dep = s.depths[d];
      var cloud = dep.reduced || dep.predicted;
      path.push(mean(dep.predicted));
      var fade = 1 - 0.6 * d / Math.max(1, s.depths.length - 1);
      circles(g, cloud, "plan depth-" + (d + 1), 18, 1, 6, "plan depth " + (d + 1) + (dep.reduced ? " (reduced)" : " (prediction)"),
        "fill:" + p.colour + ";stroke:" + p.colour + ";opacity:" + fmt(fade, 2));
    }
    el("polyline", { "class": "planpath", style: "stroke:" + p.colour,
      points: path.map(function (q) { return fmt(px(q[0]), 1) + "," + fmt(py(q[1]), 1); }).join(" ") }, g);
    // Planning to look: every branch's posterior at the branching depths of the plan's path
    // (the followed one is the plan's own mixture above), hollow.
    var branchings = s.branches || [];
    for (var bd = 0; bd < branchings.length; bd++) {
      for (var bj = 0; bj < branchings[bd].branches.length; bj++) {
        if (bj === branchings[bd].followed) { continue; }
        var br = branchings[bd].branches[bj];
        circles(g, br.posterior, "branch", 14, 1, 5, "depth " + branchings[bd].depth + " branch " + bj + " (p " + fmt(br.p, 3) + ") posterior",
          "fill:none;stroke:" + p.colour + ";opacity:0.6");
      }
    }
    circles(g, s.root, "root", 20, 1.5, 7, "root mixture");
    var kk = Math.min(k, p.truth.length - 1);
    var t = p.truth[ended ? p.truth.length - 1 : kk];
    el("circle", { "class": "truth-now", cx: fmt(px(t[0]), 1), cy: fmt(py(t[1]), 1), r: fmt(6 / zoom, 2),
      "data-x": t[0], "data-y": t[1], "data-w": 1, "data-what": "truth" }, g);
    var e = p.estimate[Math.min(k, p.estimate.length - 1)];
    var ex = px(e[0]), ey = py(e[1]);
    var c5 = 5 / zoom;
    frameView(panel, e);
    el("path", { "class": "est-now", d: "M" + fmt(ex - c5, 2) + "," + fmt(ey - c5, 2) + " l" + fmt(2 * c5, 2) + "," + fmt(2 * c5, 2) +
      " m0," + fmt(-2 * c5, 2) + " l" + fmt(-2 * c5, 2) + "," + fmt(2 * c5, 2),
      "data-x": e[0], "data-y": e[1], "data-w": 1, "data-what": "estimate" }, g);
    var st = s.stats;
    panel.status.textContent = (ended ? "run ended after " + p.steps.length + " decisions (" + p.stop + "); showing the last\n" : "") +
      "step " + s.k + ": input " + s.input + " (" + inputLabel(p.inputs[s.input], p.input_axes) + "), plan [" + s.plan.join(" ") + "], value " +
      fmt(s.value, 4) + (s.complete ? "" : " (search cut short by a budget)") + "\ndecision " + fmt(s.ms, 2) + " ms; nodes expanded " +
      st[0] + ", pruned " + st[1] + ", leaves " + st[2] + ", propagations " + st[3] + ", reductions " + st[4] +
      "\n" + (s.particles ? s.particles.xy.length / 2 + " distinct particles, " : "") + s.root.xy.length / 2 +
      " root Diracs; truth (" + fmt(t[0], LEN + 1) + ", " + fmt(t[1], LEN + 1) + ") " + UNIT;
    // Values of the first inputs.
    var lo = Math.min.apply(null, s.input_values), hi = Math.max.apply(null, s.input_values);
    var rows = ["<table><tr><th>first input</th><th>best value below it (exact)</th><th></th></tr>"];
    for (var u = 0; u < s.input_values.length; u++) {
      var v = s.input_values[u];
      var width = hi > lo ? 4 + 96 * (v - lo) / (hi - lo) : 100;
      rows.push("<tr class=\"" + (u === s.input ? "chosen" : "") + "\"><td>" + (u === s.input ? "\u25b6 " : "") + u + ": " +
        inputLabel(p.inputs[u], p.input_axes) + "</td><td>" + fmt(v, 4) + "</td><td><span class=\"bar\" style=\"width:" + fmt(width, 0) +
        "px;background:" + (u === s.input ? p.colour : "#999") + "\"></span></td></tr>");
    }
    rows.push("</table>");
    for (var b = 0; b < branchings.length; b++) {
      var bb = branchings[b];
      rows.push("<table class=\"branches\"><tr><th>depth " + bb.depth + ": measurement</th><th>probability</th><th>then</th><th>value</th></tr>");
      for (var j = 0; j < bb.branches.length; j++) {
        var x = bb.branches[j];
        rows.push("<tr class=\"" + (j === bb.followed ? "chosen" : "") + "\"><td>" + (j === bb.followed ? "\u25b6 " : "") +
          x.z.map(function (v) { return fmt(v, 3); }).join(", ") + "</td><td>" + fmt(x.p, 3) + "</td><td>" + x.input + ": " +
          inputLabel(p.inputs[x.input], p.input_axes) + "</td><td>" + fmt(x.value, 4) + "</td></tr>");
      }
      rows.push("</table>");
    }
    panel.values.innerHTML = rows.join("");
    return drawn;
  }

  var current = 0;
  function show(k) {
    current = Math.max(0, Math.min(steps - 1, k));
    slider.value = String(current);
    stepno.textContent = "step " + current + " / " + (steps - 1);
    return panels.map(function (panel) { return drawPanel(panel, current); });
  }
  var timer = null;
  function play(on) {
    if (timer) { clearInterval(timer); timer = null; }
    if (on) {
      if (current >= steps - 1) { show(0); }
      timer = setInterval(function () { if (current >= steps - 1) { play(false); } else { show(current + 1); } }, 400);
    }
    playButton.textContent = timer ? "pause" : "play";
  }
  slider.addEventListener("input", function () { show(Number(slider.value)); });
  zoomSelect.addEventListener("change", function () { zoom = Number(zoomSelect.value) || 1; show(current); });
  playButton.addEventListener("click", function () { play(!timer); });
  document.addEventListener("keydown", function (e) {
    if (e.target === slider && (e.key === "ArrowLeft" || e.key === "ArrowRight")) { return; }
    if (e.key === "ArrowRight") { show(current + 1); } else if (e.key === "ArrowLeft") { show(current - 1); }
    else if (e.key === "Home") { show(0); } else if (e.key === "End") { show(steps - 1); }
    else if (e.key === " ") { play(!timer); } else { return; }
    e.preventDefault();
  });
  document.addEventListener("mouseover", function (e) {
    var t = e.target;
    if (t && t.getAttribute && t.getAttribute("data-x") !== null) {
      info.textContent = t.getAttribute("data-what") + ": x = " + fmt(t.getAttribute("data-x"), LEN + 2) + " " + UNIT + ", y = " +
        fmt(t.getAttribute("data-y"), LEN + 2) + " " + UNIT + ", weight " + Number(t.getAttribute("data-w")).toPrecision(4);
    }
  });

  var hash = window.location.hash || "";
  var start = /step=(\d+)/.exec(hash);
  var zoomed = /zoom=(\d+)/.exec(hash);
  if (zoomed) { zoom = Number(zoomed[1]) || 1; zoomSelect.value = String(zoom); }
  if (hash.indexOf("selftest") >= 0) {
    var counts = [], ok = true;
    for (var k = 0; k < steps; k++) {
      var drawn = show(k);
      var dom = panels.map(function (panel) { return panel.dyn.querySelectorAll("circle.particle").length; });
      var expected = panels.map(function (panel) {
        var s = panel.data.steps[Math.min(k, panel.data.steps.length - 1)];
        return s && s.particles ? s.particles.xy.length / 2 : 0;
      });
      for (var i = 0; i < dom.length; i++) { if (dom[i] !== expected[i] || dom[i] !== drawn[i]) { ok = false; } }
      counts.push(dom);
    }
    var report = { ok: ok && errors.length === 0, steps: steps, methods: panels.map(function (p) { return p.data.method; }),
      particles: counts, errors: errors };
    var pre = document.getElementById("selftest");
    pre.textContent = JSON.stringify(report);
    pre.hidden = false;
    document.title = "selftest " + (report.ok ? "ok" : "FAIL");
  }
  show(start ? Number(start[1]) : 0);
})();
