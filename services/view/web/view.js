// The live view's page: draws the frames formation_view sends on its
// WebSocket (subprotocol formation.view.v1). No library, nothing from the
// internet. window.formationView exposes what was drawn (for the tests).
"use strict";
(function () {
  const COLOURS = ["#1e78b4", "#e6550d", "#31a354", "#756bb1", "#d62728", "#17becf", "#bcbd22", "#8c564b", "#e377c2"];
  const WINDOW = 20; // [s] simulated time shown in the charts
  const trails = new Map(); // robot -> [[t, x, y]]
  const charts = new Map(); // follower -> [[t, detj, nees, range]]
  const planned = []; // the leader's planned path (active sensing): [[t, x, y]]
  let last = null;
  const state = { connected: false, closedAt: null, frames: 0, chartPoints: 0, lastChartTime: null, robots: [], estimates: [], view: null,
                  leaderInput: null, plannedPoints: 0 };
  window.formationView = state;

  function follower_colour(f) { return COLOURS[f % COLOURS.length]; }
  function nice_step(raw) {
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10) * p;
  }

  function connect() {
    const ws = new WebSocket("ws://" + location.host + "/", "formation.view.v1");
    ws.onopen = () => {
      state.connected = true;
      document.getElementById("status").textContent = "connected";
    };
    ws.onclose = () => {
      state.connected = false;
      if (state.closedAt === null) state.closedAt = Date.now();  // [ms, wall] the first loss of the view
      document.getElementById("status").textContent = "disconnected: retrying";
      setTimeout(connect, 1000);
    };
    ws.onmessage = (ev) => {
      const f = JSON.parse(ev.data);
      for (const h of f.history) {
        const [kind, id, t, a, b, c] = h;
        if (kind === 0) {
          if (!trails.has(id)) trails.set(id, []);
          trails.get(id).push([t, a, b]);
        } else if (kind === 2) {
          planned.push([t, a, b]);
          if (planned.length > 20000) planned.shift();
          state.plannedPoints++;
        } else if (kind === 1) {
          if (!charts.has(id)) charts.set(id, []);
          charts.get(id).push([t, a, b, c]);
          state.chartPoints++;
          state.lastChartTime = t;
        }
      }
      for (const [, pts] of charts) while (pts.length && pts[0][0] < f.t - 3 * WINDOW) pts.shift();
      last = f;
      state.frames++;
      dirty = true;
    };
  }

  // World view: fit every trail and robot, equal scale on both axes.
  function draw_world() {
    const cv = document.getElementById("world");
    const g = cv.getContext("2d");
    g.fillStyle = "#fff";
    g.fillRect(0, 0, cv.width, cv.height);
    if (!last) return;
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
    const grow = (x, y) => { xmin = Math.min(xmin, x); xmax = Math.max(xmax, x); ymin = Math.min(ymin, y); ymax = Math.max(ymax, y); };
    for (const r of last.robots) grow(r.x, r.y);
    for (const [, pts] of trails) for (const p of pts) grow(p[1], p[2]);
    for (const p of planned) grow(p[1], p[2]);
    for (const e of last.estimates) { if (e.marker) grow(e.marker.x, e.marker.y); if (e.slot) grow(e.slot.x, e.slot.y); }
    if (!isFinite(xmin)) return;
    const margin = 0.5;
    xmin -= margin; xmax += margin; ymin -= margin; ymax += margin;
    const scale = Math.min(cv.width / (xmax - xmin), cv.height / (ymax - ymin));
    const ox = (cv.width - scale * (xmax - xmin)) / 2 - scale * xmin;
    const oy = (cv.height + scale * (ymax - ymin)) / 2 + scale * ymin;
    const px = (x) => ox + scale * x, py = (y) => oy - scale * y;
    state.view = { scale: scale, ox: ox, oy: oy, width: cv.width, height: cv.height };
    cv.dataset.scale = scale; cv.dataset.ox = ox; cv.dataset.oy = oy;
    // Grid every metre.
    g.strokeStyle = "#eee"; g.lineWidth = 1; g.fillStyle = "#999"; g.font = "11px sans-serif";
    for (let x = Math.ceil(xmin); x <= xmax; x++) {
      g.beginPath(); g.moveTo(px(x), 0); g.lineTo(px(x), cv.height); g.stroke(); g.fillText(x + " m", px(x) + 2, cv.height - 4);
    }
    for (let y = Math.ceil(ymin); y <= ymax; y++) {
      g.beginPath(); g.moveTo(0, py(y)); g.lineTo(cv.width, py(y)); g.stroke(); g.fillText(y + " m", 2, py(y) - 2);
    }
    for (const [id, pts] of trails) {
      g.strokeStyle = id === 0 ? "#90b4d4" : "#bdbdbd"; g.lineWidth = 1.5; g.beginPath();
      pts.forEach((p, i) => (i ? g.lineTo(px(p[1]), py(p[2])) : g.moveTo(px(p[1]), py(p[2]))));
      g.stroke();
    }
    // Active sensing: the planned path dashed, and what the leader adds to it.
    const li = last.leader_input;
    if (planned.length >= 2) {
      g.strokeStyle = "#1e78b4"; g.lineWidth = 1; g.setLineDash([6, 4]); g.beginPath();
      planned.forEach((p, i) => (i ? g.lineTo(px(p[1]), py(p[2])) : g.moveTo(px(p[1]), py(p[2]))));
      g.stroke(); g.setLineDash([]);
    }
    if (li && li.active) {
      g.fillStyle = li.excitation_on ? "#1e78b4" : "#777"; g.font = "12px sans-serif";
      g.fillText("active sensing " + (li.excitation_on ? "ON" : "off") + ": excitation " +
                 li.excitation.toFixed(2) + " rad/s, cross-track " + (1000 * li.cross_track).toFixed(1) + " mm", 8, 16);
    }
    state.leaderInput = li || null;
    for (const e of last.estimates) {
      const c = e.lost || e.held ? "#c62828" : e.observable ? "#2e7d32" : "#f9a825";
      if (e.slot) {
        g.strokeStyle = "#90caf9"; g.lineWidth = 2; g.beginPath();
        g.arc(px(e.slot.x), py(e.slot.y), 7, 0, 2 * Math.PI); g.stroke();
      }
      if (e.marker && e.ellipse) {
        g.strokeStyle = c; g.lineWidth = 2; g.beginPath();
        g.ellipse(px(e.marker.x), py(e.marker.y), Math.max(1, scale * e.ellipse.a), Math.max(1, scale * e.ellipse.b),
                  -e.ellipse.angle, 0, 2 * Math.PI);
        g.stroke();
        g.fillStyle = c; g.beginPath(); g.arc(px(e.marker.x), py(e.marker.y), 3, 0, 2 * Math.PI); g.fill();
        g.font = "12px sans-serif";
        g.fillText("F" + e.follower + (e.lost ? " lost" : e.held ? " held" : e.observable ? "" : " unobservable"),
                   px(e.marker.x) + 8, py(e.marker.y) - 8);
      }
    }
    const drawn = [];
    const list = document.getElementById("robots");
    for (const r of last.robots) {
      const x = px(r.x), y = py(r.y), size = 10;
      g.save(); g.translate(x, y); g.rotate(-r.theta);
      g.fillStyle = r.id === 0 ? "#1e78b4" : "#757575";
      g.beginPath(); g.moveTo(1.6 * size, 0); g.lineTo(-size, 0.8 * size); g.lineTo(-size, -0.8 * size); g.closePath(); g.fill();
      g.restore();
      drawn.push({ id: r.id, t: r.t, x: r.x, y: r.y, theta: r.theta, px: x, py: y });
      let li = document.getElementById("robot-" + r.id);
      if (!li) { li = document.createElement("li"); li.id = "robot-" + r.id; list.appendChild(li); }
      Object.assign(li.dataset, { robot: r.id, t: r.t, x: r.x, y: r.y, theta: r.theta, px: x, py: y });
    }
    state.robots = drawn;
    state.estimates = last.estimates;
  }

  function draw_chart(id, index, opts) {
    const cv = document.getElementById(id);
    const g = cv.getContext("2d");
    g.fillStyle = "#fff"; g.fillRect(0, 0, cv.width, cv.height);
    if (!last) return;
    const t1 = Math.max(WINDOW, last.t), t0 = t1 - WINDOW;
    let lo = Infinity, hi = -Infinity;
    for (const [, pts] of charts) for (const p of pts) if (p[0] >= t0 && p[index] !== null) {
      const v = opts.log ? Math.log10(Math.max(p[index], 1e-3)) : p[index];
      lo = Math.min(lo, v); hi = Math.max(hi, v);
    }
    if (opts.band) { lo = Math.min(lo, Math.log10(opts.band[0])); hi = Math.max(hi, Math.log10(opts.band[1])); }
    if (!isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const pad = 0.05 * (hi - lo); lo -= pad; hi += pad;
    const L = 56, R = 8, T = 6, B = 22, w = cv.width - L - R, h = cv.height - T - B;
    const X = (t) => L + (w * (t - t0)) / WINDOW, Y = (v) => T + h * (1 - (v - lo) / (hi - lo));
    g.strokeStyle = "#ccc"; g.strokeRect(L, T, w, h);
    g.fillStyle = "#555"; g.font = "11px sans-serif";
    // Ticks on a 1-2-5 grid (decades on a log axis).
    const step = opts.log ? 1 : nice_step((hi - lo) / 4);
    for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-12; v += step) {
      const label = opts.log ? String(Number(Math.pow(10, v).toPrecision(1))) : String(Number(v.toPrecision(3)));
      g.fillText(label, 2, Y(v) + 4);
      g.strokeStyle = "#f0f0f0"; g.beginPath(); g.moveTo(L, Y(v)); g.lineTo(L + w, Y(v)); g.stroke();
    }
    g.textAlign = "center";
    for (let t = Math.ceil(t0 / 5) * 5; t <= t1 + 1e-9; t += 5) g.fillText(t.toFixed(0), X(t), cv.height - 6);
    g.textAlign = "left";
    if (opts.band) {
      g.fillStyle = "rgba(46,125,50,0.12)";
      const a = Y(Math.log10(opts.band[1])), b = Y(Math.log10(opts.band[0]));
      g.fillRect(L, a, w, b - a);
    }
    if (opts.zero && lo < 0 && hi > 0) { g.strokeStyle = "#999"; g.beginPath(); g.moveTo(L, Y(0)); g.lineTo(L + w, Y(0)); g.stroke(); }
    for (const [f, pts] of charts) {
      g.strokeStyle = follower_colour(f); g.lineWidth = 1.5; g.beginPath();
      let pen = false;
      for (const p of pts) {
        if (p[0] < t0 || p[index] === null) { pen = false; continue; } // a gap where the value is missing
        const v = opts.log ? Math.log10(Math.max(p[index], 1e-3)) : p[index];
        if (pen) g.lineTo(X(p[0]), Y(v)); else g.moveTo(X(p[0]), Y(v));
        pen = true;
      }
      g.stroke();
    }
  }

  function draw_health() {
    if (!last) return;
    const body = document.querySelector("#health tbody");
    body.innerHTML = "";
    for (const p of last.processes) {
      const tr = document.createElement("tr");
      const name = p.topic.replace("formation/health/", "");
      const cells = [name, p.alive ? "alive" : "silent " + p.age.toFixed(1) + " s", p.t.toFixed(1), p.published,
                     p.received, p.missed_deadlines, p.safety_events];
      cells.forEach((c, i) => { const td = document.createElement("td"); td.textContent = c; if (i === 1 && !p.alive) td.className = "silent"; tr.appendChild(td); });
      body.appendChild(tr);
    }
    const legend = document.getElementById("chart-legend");
    legend.innerHTML = "";
    for (const f of charts.keys()) {
      const s = document.createElement("span");
      s.innerHTML = '<i style="background:' + follower_colour(f) + '"></i>follower ' + f;
      legend.appendChild(s);
    }
    document.getElementById("clock").textContent = "t = " + last.t.toFixed(2) + " s";
  }

  // Drawn once per frame received (25 a second), not at every display refresh:
  // a browser beside a run costs the machine what it must.
  let dirty = true;
  function frame() {
    if (dirty) {
      dirty = false;
      draw_world();
      draw_chart("chart-detj", 1, { zero: true });
      draw_chart("chart-nees", 2, { log: true, band: last ? last.nees_band : null });
      draw_chart("chart-range", 3, { zero: true });
      draw_health();
    }
    requestAnimationFrame(frame);
  }
  connect();
  requestAnimationFrame(frame);
})();
