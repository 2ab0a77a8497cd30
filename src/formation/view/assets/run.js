/* formation view of one run: a map of the robots at a time cursor, charts over time, the event list. */
(function () {
  "use strict";
  const C = window.formationCommon;
  const data = C.data();
  const K = data.t.length, N = data.names.length;
  const D = data.D, dd = data.d;
  const st = { k: 0, playing: false, speed: 1, simTime: data.t[0], last: null };
  const $ = function (id) { return document.getElementById(id); };
  const canvas = $("map");
  const modeColor = data.modes.map(function (m) { return m.color; });
  const modeByName = {};
  data.modes.forEach(function (m, i) { modeByName[m.name] = i; });
  const TAIL = Math.min(K, 600);  // samples of the path drawn bold behind each robot
  const OBST = data.obstacles || [];  // circles (moving ones at their place at the cursor), walls, polygons
  let staticLayer = null, staticKey = "";

  const cam = new C.Camera(canvas, function () { draw(); });

  // ---- the map --------------------------------------------------------------------------------------
  function bounds() {
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (let i = 0; i < N; i++) {
      for (let k = 0; k < K; k++) {
        const x = data.x[i][k], y = data.y[i][k];
        if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y;
      }
    }
    OBST.forEach(function (o) {  // the static obstacles in view too
      const xs = o.kind === "circle" ? (o.vx || o.vy ? [] : [o.x - o.r, o.x + o.r])
        : o.kind === "wall" ? [o.x0, o.x1] : o.xs;
      const ys = o.kind === "circle" ? (o.vx || o.vy ? [] : [o.y - o.r, o.y + o.r])
        : o.kind === "wall" ? [o.y0, o.y1] : o.ys;
      xs.forEach(function (x) { if (x < x0) x0 = x; if (x > x1) x1 = x; });
      ys.forEach(function (y) { if (y < y0) y0 = y; if (y > y1) y1 = y; });
    });
    const m = (D || 0) + (dd || 0) + 1;
    return [x0 - m, x1 + m, y0 - m, y1 + m];
  }

  function drawStatic() {  // the grid and every whole path, faint: once per camera
    const layer = document.createElement("canvas");
    layer.width = canvas.width; layer.height = canvas.height;
    const ctx = layer.getContext("2d");
    ctx.setTransform(cam.dpr, 0, 0, cam.dpr, 0, 0);
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, cam.w, cam.h);
    C.drawGrid(ctx, cam);
    ctx.lineWidth = 1.2; ctx.globalAlpha = 0.45;
    for (let i = 0; i < N; i++) {
      ctx.strokeStyle = data.colors[i]; ctx.beginPath();
      let lx = null, ly = null;
      for (let k = 0; k < K; k++) {
        const p = cam.toPx(data.x[i][k], data.y[i][k]);
        if (lx !== null && Math.abs(p[0] - lx) < 0.5 && Math.abs(p[1] - ly) < 0.5 && k < K - 1) continue;
        if (lx === null) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
        lx = p[0]; ly = p[1];
      }
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
    return layer;
  }

  function marker(ctx, e, past) {
    if (e.x === null || e.y === null) return;
    const p = cam.toPx(e.x, e.y);
    ctx.globalAlpha = past ? 1 : 0.3;
    ctx.lineWidth = 1.5;
    if (e.event === "collision") {
      ctx.strokeStyle = "#c62828"; ctx.beginPath();
      ctx.moveTo(p[0] - 4, p[1] - 4); ctx.lineTo(p[0] + 4, p[1] + 4);
      ctx.moveTo(p[0] - 4, p[1] + 4); ctx.lineTo(p[0] + 4, p[1] - 4); ctx.stroke();
    } else if (e.event === "switch-to-ll") {
      const m = modeByName["LL-case" + e.case];
      ctx.fillStyle = m !== undefined ? modeColor[m] : "#fdae6b"; ctx.strokeStyle = "#444"; ctx.beginPath();
      ctx.moveTo(p[0], p[1] - 5); ctx.lineTo(p[0] + 5, p[1] + 4); ctx.lineTo(p[0] - 5, p[1] + 4); ctx.closePath();
      ctx.fill(); ctx.stroke();
    } else {
      ctx.fillStyle = modeColor[modeByName.VR !== undefined ? modeByName.VR : 0]; ctx.strokeStyle = "#444";
      ctx.beginPath(); ctx.rect(p[0] - 3.5, p[1] - 3.5, 7, 7); ctx.fill(); ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }

  function contactsAt(k) {
    const out = [];
    if (D === null) return out;
    for (let i = 0; i < N; i++) {
      for (let j = i + 1; j < N; j++) {
        const dist = Math.hypot(data.x[i][k] - data.x[j][k], data.y[i][k] - data.y[j][k]);
        if (dist < 2 * D) out.push({ a: data.names[i], b: data.names[j], i: i, j: j, distance: dist });
      }
    }
    return out;
  }

  function drawObstacles(ctx, t) {  // grey shapes with their names; a moving circle where it is at t
    ctx.font = "11px system-ui, sans-serif"; ctx.textAlign = "center";
    OBST.forEach(function (o) {
      ctx.strokeStyle = "#404040"; ctx.fillStyle = "rgba(184, 184, 184, 0.85)"; ctx.lineWidth = 1.5;
      ctx.beginPath();
      let at;
      if (o.kind === "circle") {
        at = cam.toPx(o.x + o.vx * t, o.y + o.vy * t);
        ctx.arc(at[0], at[1], Math.max(o.r * cam.scale, 1.5), 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      } else if (o.kind === "wall") {
        const a = cam.toPx(o.x0, o.y0), b = cam.toPx(o.x1, o.y1);
        ctx.lineWidth = 3; ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
        at = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2];
      } else {
        let sx = 0, sy = 0;
        o.xs.forEach(function (x, j) {
          const p = cam.toPx(x, o.ys[j]); sx += p[0]; sy += p[1];
          if (j === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
        });
        ctx.closePath(); ctx.fill(); ctx.stroke();
        at = [sx / o.xs.length, sy / o.xs.length];
      }
      ctx.fillStyle = "#222"; ctx.fillText(o.name, at[0], at[1] + 4);
    });
    ctx.textAlign = "start";
  }

  function draw() {
    const ctx = cam.resize();
    const key = cam.version + ":" + canvas.width + "x" + canvas.height;
    if (key !== staticKey) { staticLayer = drawStatic(); staticKey = key; }
    const k = st.k, t = data.t[k];
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(staticLayer, 0, 0);
    ctx.setTransform(cam.dpr, 0, 0, cam.dpr, 0, 0);
    drawObstacles(ctx, t);
    data.events.forEach(function (e) { marker(ctx, e, e.t <= t); });
    ctx.lineWidth = 2;
    for (let i = 0; i < N; i++) {  // the recent path
      ctx.strokeStyle = data.colors[i]; ctx.beginPath();
      for (let s = Math.max(0, k - TAIL); s <= k; s++) {
        const p = cam.toPx(data.x[i][s], data.y[i][s]);
        if (s === Math.max(0, k - TAIL)) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
      }
      ctx.stroke();
    }
    if (data.desired) {  // each follower's desired place
      for (let i = 1; i < N; i++) {
        const p = cam.toPx(data.desired.x[i][k], data.desired.y[i][k]);
        ctx.strokeStyle = data.colors[i]; ctx.lineWidth = 1.5; ctx.beginPath();
        ctx.moveTo(p[0] - 5, p[1]); ctx.lineTo(p[0] + 5, p[1]); ctx.moveTo(p[0], p[1] - 5); ctx.lineTo(p[0], p[1] + 5);
        ctx.stroke();
      }
    }
    const body = Math.max((D || 0.5) * cam.scale, 3), safe = ((D || 0) + (dd || 0)) * cam.scale;
    for (let i = 0; i < N; i++) {  // safety circles, then bodies with their heading, then names
      const p = cam.toPx(data.x[i][k], data.y[i][k]);
      if (safe > body) {
        ctx.strokeStyle = data.colors[i]; ctx.lineWidth = 1; ctx.setLineDash([4, 3]); ctx.beginPath();
        ctx.arc(p[0], p[1], safe, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
      }
    }
    for (let i = 0; i < N; i++) {
      const p = cam.toPx(data.x[i][k], data.y[i][k]), th = data.theta[i][k];
      ctx.fillStyle = modeColor[data.mode[i][k]]; ctx.strokeStyle = data.colors[i]; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(p[0], p[1], body, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      ctx.strokeStyle = "#111"; ctx.beginPath(); ctx.moveTo(p[0], p[1]);
      ctx.lineTo(p[0] + body * Math.cos(th), p[1] - body * Math.sin(th)); ctx.stroke();
    }
    ctx.font = "12px system-ui, sans-serif";
    for (let i = 0; i < N; i++) {
      const p = cam.toPx(data.x[i][k], data.y[i][k]);
      ctx.fillStyle = data.colors[i];
      ctx.fillText(data.names[i], p[0] + Math.max(safe, body) * 0.72 + 3, p[1] - Math.max(safe, body) * 0.72 - 3);
    }
    const contacts = contactsAt(k);
    contacts.forEach(function (c) {
      const a = cam.toPx(data.x[c.i][k], data.y[c.i][k]), b = cam.toPx(data.x[c.j][k], data.y[c.j][k]);
      ctx.strokeStyle = "#d50000"; ctx.lineWidth = 3;
      ctx.beginPath(); ctx.arc(a[0], a[1], body + 4, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.arc(b[0], b[1], body + 4, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    });
    if (contacts.length) {
      ctx.fillStyle = "#d50000"; ctx.font = "bold 13px system-ui, sans-serif";
      ctx.fillText("contact: " + contacts.map(function (c) { return c.a + "-" + c.b; }).join(", "), 8, 16);
    }
    charts.forEach(function (ch) { ch.draw(t); });
    updatePanel(k, t);
  }

  // ---- controls -------------------------------------------------------------------------------------
  const slider = $("slider"), play = $("play"), clock = $("clock"), speed = $("speed");
  slider.max = String(K - 1);
  function setK(k, keepPlaying) {
    st.k = Math.min(Math.max(Math.round(k), 0), K - 1);
    st.simTime = data.t[st.k];
    if (!keepPlaying) pause();
    slider.value = String(st.k);
    draw();
  }
  function setTime(t) { setK(C.nearestIndex(data.t, t)); }
  function frame(ts) {
    if (!st.playing) return;
    if (st.last !== null) st.simTime += (ts - st.last) / 1000 * st.speed;
    st.last = ts;
    const k = C.indexAtOrBefore(data.t, st.simTime);
    if (k !== st.k) { st.k = k; slider.value = String(k); draw(); }
    if (st.simTime >= data.t[K - 1]) { pause(); return; }
    requestAnimationFrame(frame);
  }
  function start() {
    if (st.playing) return;
    if (st.k >= K - 1) { st.k = 0; st.simTime = data.t[0]; }
    st.playing = true; st.last = null; play.textContent = "pause";
    requestAnimationFrame(frame);
  }
  function pause() { st.playing = false; play.textContent = "play"; }
  play.addEventListener("click", function () { if (st.playing) pause(); else start(); });
  slider.addEventListener("input", function () { setK(+slider.value, st.playing); });
  speed.addEventListener("change", function () { st.speed = +speed.value; });
  $("fit").addEventListener("click", function () { cam.fit(); });
  document.addEventListener("keydown", function (e) {
    if (e.target && (e.target.tagName === "SELECT" || e.target.tagName === "INPUT" && e.target.type !== "range")) return;
    if (e.key === " ") { e.preventDefault(); if (st.playing) pause(); else start(); }
    else if (e.key === "ArrowRight") { e.preventDefault(); setK(st.k + 1); }
    else if (e.key === "ArrowLeft") { e.preventDefault(); setK(st.k - 1); }
  });

  // ---- charts ---------------------------------------------------------------------------------------
  const charts = [];
  const box = $("charts");
  function chart(title, opts, keys) {
    const c = C.el("canvas", null, "chart");
    box.appendChild(c);
    if (keys) {  // what each line is
      const lg = C.el("div", null, "legend");
      keys.forEach(function (key) {
        const s = C.el("span"), sw = C.el("span", null, "line");
        sw.style.borderTop = "2px " + (key.dash ? "dashed " : "solid ") + key.color;
        s.appendChild(sw); s.appendChild(document.createTextNode(key.label)); lg.appendChild(s);
      });
      box.appendChild(lg);
    }
    opts.title = title; opts.t = data.t; opts.onPick = setTime;
    const ch = new C.TimeChart(c, opts);
    ch.name = title;
    charts.push(ch);
    return ch;
  }
  const evTicks = data.events.map(function (e) {
    return { t: e.t, color: e.event === "collision" ? "#c62828" : e.event === "switch-to-ll" ? "#e67e22" : "#2e86c1" };
  });
  const dist = data.distance;
  const dseries = dist.pairs.map(function (p, n) {
    return { values: dist.values[n], color: data.colors[p[1]], dash: p[0] === 0 ? [] : [5, 3],
             label: data.names[p[0]] + "-" + data.names[p[1]] };
  });
  if (dist.envelope) dseries.push({ values: dist.envelope, color: "#000", width: 2.2, label: "minimum of all" });
  const hlines = [];
  if (D !== null && dd !== null) hlines.push({ y: 2 * (D + dd), color: "#e67e22", dash: [6, 3], label: "2(D+d) collision" });
  if (D !== null) hlines.push({ y: 2 * D, color: "#c62828", label: "2D contact" });
  const bands = dist.contacts.map(function (c) { return { t0: c.t0, t1: c.t1, color: "rgba(213,0,0,0.18)" }; });
  if (dseries.length) {
    chart("distance between robots [m]" + (dist.envelope ? " (closest " + dist.pairs.length + " of " +
          dist.all_pairs + " pairs, black: minimum of all)" : ""),
          { series: dseries, hlines: hlines, bands: bands, ticks: evTicks, zero: true },
          dseries.map(function (d) { return { label: d.label, color: d.color, dash: d.dash && d.dash.length }; })
            .concat(bands.length ? [{ label: "contact (red band)", color: "rgba(213,0,0,0.5)" }] : []));
  }
  data.inputs.forEach(function (u, j) {
    chart("input " + u.name + " (each robot's colour; ticks at the top: events)",
          { series: u.values.map(function (v, i) { return { values: v, color: data.colors[i] }; }), ticks: evTicks },
          j === data.inputs.length - 1 ? data.names.map(function (n, i) { return { label: n, color: data.colors[i] }; })
                                       : null);
  });

  // ---- legend, summary, event list, the robots at the cursor ------------------------------------------
  const legend = $("legend");
  data.names.forEach(function (n, i) {
    const s = C.el("span"), sw = C.el("span", null, "sw");
    sw.style.borderColor = data.colors[i]; sw.style.background = "#fff";
    s.appendChild(sw); s.appendChild(document.createTextNode(n + (i === 0 ? " (reference)" : "")));
    legend.appendChild(s);
  });
  const used = {};
  data.mode.forEach(function (row) { row.forEach(function (m) { used[m] = true; }); });
  data.modes.forEach(function (m, i) {
    if (!used[i]) return;
    const s = C.el("span"), sw = C.el("span", null, "sq");
    sw.style.background = m.color;
    s.appendChild(sw); s.appendChild(document.createTextNode(m.label));
    legend.appendChild(s);
  });
  legend.appendChild(C.el("span", "x collision  \u25B2 switch to l-l  \u25A0 switch to VR  + desired place"));

  $("title").textContent = "formation view: " + data.title;
  const sm = data.summary, parts = [data.scenario + " [" + data.supervisor + "]"];
  if (sm.duration !== undefined) parts.push(C.fmt(sm.duration, 2) + " s, dt " + sm.dt + " s");
  if (D !== null) parts.push("D " + D + " m, d " + dd + " m");
  if (sm.min_distance_overall !== undefined) parts.push("min distance " + C.fmt(sm.min_distance_overall, 3) + " m");
  if (sm.switches !== undefined) parts.push("switches " + sm.switches);
  if (sm.reached !== undefined) parts.push("reached " + sm.reached);
  if (sm.interventions) parts.push("interventions " + sm.interventions);
  if (data.samples !== K) parts.push(K + " of " + data.samples + " saved samples shown (every " +
                                     (data.sample[1] - data.sample[0]) + "th)");
  const summary = $("summary");
  summary.textContent = parts.join(" \u00B7 ") + " \u00B7 ";
  const ct = C.el("span", sm.contact ? "contact" : "no contact", sm.contact ? "bad" : "good");
  summary.appendChild(ct);
  if (sm.contact && !dist.contacts.length) {
    summary.appendChild(document.createTextNode(" (between saved samples)"));
  }

  const rows = [];
  data.events.forEach(function (e) { rows.push({ t: e.t, robot: e.robot, event: e.event, c: e.case, other: e.other }); });
  dist.contacts.forEach(function (c) {
    rows.push({ t: c.t0, robot: data.names[c.b], event: "contact", c: null, other: data.names[c.a],
                note: "until " + C.fmt(c.t1, 2) + " s, closest " + C.fmt(c.min, 3) + " m" });
  });
  rows.sort(function (a, b) { return a.t - b.t; });
  const tbody = $("events").querySelector("tbody");
  rows.forEach(function (r) {
    const tr = C.el("tr");
    [C.fmt(r.t, 2), r.robot, r.event, r.c === null || r.c === undefined ? "" : r.c, r.other || "", r.note || ""]
      .forEach(function (v, n) { tr.appendChild(C.el("td", v, n === 0 ? "num" : "")); });
    tr.addEventListener("click", function () { setTime(r.t); });
    r.tr = tr;
    tbody.appendChild(tr);
  });
  if (!rows.length) {
    const tr = C.el("tr"), td = C.el("td", "no events");
    td.colSpan = 6; tr.appendChild(td); tbody.appendChild(tr);
  }

  const robotBody = $("robots").querySelector("tbody");
  const cells = data.names.map(function (n, i) {
    const tr = C.el("tr");
    const out = [n, "", "", "", ""].concat(data.inputs.map(function () { return ""; }))
      .map(function (v, j) { const td = C.el("td", v, j >= 2 ? "num" : ""); tr.appendChild(td); return td; });
    tr.style.color = data.colors[i];
    robotBody.appendChild(tr);
    return out;
  });
  const head = $("robots").querySelector("thead tr");
  data.inputs.forEach(function (u) { head.appendChild(C.el("th", u.name, "num")); });

  function updatePanel(k, t) {
    clock.textContent = "t = " + t.toFixed(2) + " s / " + data.t[K - 1].toFixed(2) + " s";
    let cur = null;
    rows.forEach(function (r) { if (r.t <= t + 1e-9) cur = r; r.tr.classList.remove("current"); });
    if (cur) cur.tr.classList.add("current");
    for (let i = 0; i < N; i++) {
      const c = cells[i];
      c[1].textContent = data.modes[data.mode[i][k]].name;
      c[2].textContent = data.x[i][k].toFixed(3);
      c[3].textContent = data.y[i][k].toFixed(3);
      c[4].textContent = data.theta[i][k].toFixed(3);
      data.inputs.forEach(function (u, j) { c[5 + j].textContent = u.values[i][k].toFixed(3); });
    }
  }

  // ---- what a test (or a user at the console) reads ---------------------------------------------------
  window.formationView = {
    data: data,
    state: function () {
      const k = st.k;
      return {
        k: k, sample: data.sample[k], t: data.t[k], samples: K, playing: st.playing, speed: st.speed,
        view: cam.state(),
        robots: data.names.map(function (n, i) {
          const p = cam.toPx(data.x[i][k], data.y[i][k]);
          return { name: n, x: data.x[i][k], y: data.y[i][k], theta: data.theta[i][k],
                   mode: data.modes[data.mode[i][k]].name, color: modeColor[data.mode[i][k]], px: p[0], py: p[1] };
        }),
        contacts: contactsAt(k),
        charts: charts.map(function (ch) { const g = ch.geometry(); g.title = ch.name; return g; })
      };
    },
    setK: function (k) { setK(k); }, setTime: setTime, play: start, pause: pause,
    setSpeed: function (s) { st.speed = +s; speed.value = String(s); }, fit: function () { cam.fit(); }
  };

  window.addEventListener("resize", function () { draw(); });
  cam.resize();
  const b = bounds();
  cam.fit(b[0], b[1], b[2], b[3]);
  setK(0);
})();
