/* formation view of a sweep: the rows in a sortable table, a start map; a trial picked shows how to open its run. */
(function () {
  "use strict";
  const C = window.formationCommon;
  const data = C.data();
  const cols = data.columns;
  const R = cols.trial.length;
  const $ = function (id) { return document.getElementById(id); };
  const supCode = {};
  data.supervisors.forEach(function (s, i) { supCode[s] = i; });
  const st = { sup: data.supervisors[0], follower: data.starts.length ? 0 : -1, selected: null,
               sortKey: "trial", sortDir: 1, page: 0, tableSup: "", order: [] };
  const PAGE = 100;
  const canvas = $("startmap");
  const cam = new C.Camera(canvas, function () { drawMap(); }, function (px, py) { pick(px, py); });

  function outcomeName(r) { return data.outcomes[data.outcome[r]].name; }

  // ---- the start map --------------------------------------------------------------------------------
  function mapRows() {
    const out = [];
    for (let r = 0; r < R; r++) if (cols.supervisor[r] === st.sup) out.push(r);
    return out;
  }
  function pointOf(r) {
    const s = data.starts[st.follower];
    if (!s || s.x[r] === null || s.y[r] === null) return null;
    return [s.x[r], s.y[r]];
  }
  function fitMap() {
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    data.starts.forEach(function (s) {
      for (let r = 0; r < R; r++) {
        if (s.x[r] === null || s.y[r] === null) continue;
        x0 = Math.min(x0, s.x[r]); x1 = Math.max(x1, s.x[r]); y0 = Math.min(y0, s.y[r]); y1 = Math.max(y1, s.y[r]);
      }
    });
    if (data.relative) { x0 = Math.min(x0, 0); x1 = Math.max(x1, 0); y0 = Math.min(y0, 0); y1 = Math.max(y1, 0); }
    if (!isFinite(x0)) { x0 = -1; x1 = 1; y0 = -1; y1 = 1; }
    const m = 0.04 * Math.max(x1 - x0, y1 - y0, 1);
    cam.fit(x0 - m, x1 + m, y0 - m, y1 + m);
  }
  function drawMap() {
    const ctx = cam.resize();
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, cam.w, cam.h);
    C.drawGrid(ctx, cam);
    if (data.relative) {  // the reference's start, pointing along its heading
      const p = cam.toPx(0, 0), th = data.reference_heading || 0, c = Math.cos(th), s = Math.sin(th);
      ctx.fillStyle = "#111"; ctx.beginPath();
      ctx.moveTo(p[0] + 9 * c, p[1] - 9 * s);
      ctx.lineTo(p[0] - 6 * c + 5 * s, p[1] + 6 * s + 5 * c);
      ctx.lineTo(p[0] - 6 * c - 5 * s, p[1] + 6 * s - 5 * c);
      ctx.closePath(); ctx.fill();
    }
    const rows = mapRows(), rad = rows.length > 2000 ? 2.2 : 3.5;
    for (let o = 0; o < data.outcomes.length; o++) {
      ctx.fillStyle = data.outcomes[o].color; ctx.beginPath();
      rows.forEach(function (r) {
        if (data.outcome[r] !== o) return;
        const w = pointOf(r);
        if (!w) return;
        const p = cam.toPx(w[0], w[1]);
        ctx.moveTo(p[0] + rad, p[1]); ctx.arc(p[0], p[1], rad, 0, 2 * Math.PI);
      });
      ctx.fill();
    }
    if (st.selected !== null && cols.supervisor[st.selected] === st.sup) {
      const w = pointOf(st.selected);
      if (w) {
        const p = cam.toPx(w[0], w[1]);
        ctx.strokeStyle = "#000"; ctx.lineWidth = 2; ctx.beginPath(); ctx.arc(p[0], p[1], rad + 4, 0, 2 * Math.PI);
        ctx.stroke();
      }
    }
  }
  function pick(px, py) {
    let best = null, bd = 10;
    mapRows().forEach(function (r) {
      const w = pointOf(r);
      if (!w) return;
      const p = cam.toPx(w[0], w[1]), dist = Math.hypot(p[0] - px, p[1] - py);
      if (dist <= bd) { bd = dist; best = r; }
    });
    if (best !== null) select(best);
  }

  // ---- the selected trial ---------------------------------------------------------------------------
  function commands(r) {
    const sup = cols.supervisor[r], trial = cols.trial[r];
    const out = data.folder + "-" + sup + "-trial" + trial;
    return { replay: "formation replay " + C.shQuote(data.folder) + " --trial " + trial + " --supervisor " +
                     C.shQuote(sup),
             view: "formation view " + C.shQuote(out), out: out };
  }
  function select(r) {
    st.selected = r;
    const box = $("selected");
    box.textContent = "";
    const sup = cols.supervisor[r];
    const line = ["trial " + cols.trial[r]];
    if (cols.seed) line.push("seed " + cols.seed[r]);
    line.push(sup);
    if (cols.scenario && data.meta.kind === "scenarios") line.push(cols.scenario[r]);
    const p1 = C.el("p");
    p1.appendChild(C.el("b", line.join(" \u00B7 ")));
    p1.appendChild(document.createTextNode(" \u00B7 "));
    const o = C.el("span", outcomeName(r));
    o.style.color = data.outcomes[data.outcome[r]].color; o.style.fontWeight = "600";
    p1.appendChild(o);
    box.appendChild(p1);
    const facts = [];
    if (cols.min_distance) facts.push("min distance " + C.fmt(cols.min_distance[r], 3) + " m" +
                                      (cols.min_distance_pair ? " (" + cols.min_distance_pair[r] + ")" : ""));
    if (cols.switches) facts.push("switches " + cols.switches[r]);
    if (cols.time_to_formation) facts.push("time to formation " + (cols.time_to_formation[r] === null ? "-" :
                                           C.fmt(cols.time_to_formation[r], 2) + " s"));
    box.appendChild(C.el("p", facts.join(" \u00B7 ")));
    if (cols.error && cols.error[r]) box.appendChild(C.el("p", "error: " + cols.error[r], "bad"));
    const c = commands(r);
    box.appendChild(C.el("p", "Open its run: simulate it again into a run folder, then view that:", "hint"));
    const pre = C.el("pre", c.replay + "\n" + c.view, "cmd");
    pre.id = "command";
    box.appendChild(pre);
    const copy = C.el("button", "copy");
    copy.addEventListener("click", function () {
      if (navigator.clipboard) navigator.clipboard.writeText(pre.textContent).catch(function () {});
      const range = document.createRange(); range.selectNodeContents(pre);
      const sel = window.getSelection(); sel.removeAllRanges(); sel.addRange(range);
    });
    box.appendChild(copy);
    if (sup !== st.sup) { st.sup = sup; $("map-sup").value = sup; }
    drawMap();
    renderTable();
  }

  // ---- the table ------------------------------------------------------------------------------------
  const keys = Object.keys(cols).concat(["outcome"]);
  const numeric = {};
  keys.forEach(function (k) {
    const v = k === "outcome" ? data.outcome : cols[k];
    numeric[k] = v.every(function (x) { return x === null || typeof x === "number" || typeof x === "boolean"; });
  });
  function value(k, r) { return k === "outcome" ? outcomeName(r) : cols[k][r]; }
  function sortRows() {
    const k = st.sortKey, dir = st.sortDir;
    const idx = [];
    for (let r = 0; r < R; r++) if (!st.tableSup || cols.supervisor[r] === st.tableSup) idx.push(r);
    const v = k === "outcome" ? data.outcome : cols[k];
    idx.sort(function (a, b) {
      const x = v[a], y = v[b];
      if (x === null || x === "" || y === null || y === "") {
        if ((x === null || x === "") && (y === null || y === "")) return a - b;
        return x === null || x === "" ? 1 : -1;  // empty cells last, either way
      }
      let c = numeric[k] ? (+x) - (+y) : String(x).localeCompare(String(y));
      if (c === 0) c = (cols.trial[a] - cols.trial[b]) || (supCode[cols.supervisor[a]] - supCode[cols.supervisor[b]]);
      return dir * c || a - b;
    });
    st.order = idx;
  }
  const headRow = $("rows").querySelector("thead tr"), tbody = $("rows").querySelector("tbody");
  keys.forEach(function (k) {
    const th = C.el("th", k.replace(/_/g, " "), "sortable" + (numeric[k] ? " num" : ""));
    th.dataset.key = k;
    th.addEventListener("click", function () {
      if (st.sortKey === k) st.sortDir = -st.sortDir; else { st.sortKey = k; st.sortDir = 1; }
      st.page = 0; sortRows(); renderTable();
    });
    headRow.appendChild(th);
  });
  function renderTable() {
    Array.prototype.forEach.call(headRow.children, function (th) {
      th.classList.remove("sorted-asc", "sorted-desc");
      if (th.dataset.key === st.sortKey) th.classList.add(st.sortDir > 0 ? "sorted-asc" : "sorted-desc");
    });
    const pages = Math.max(1, Math.ceil(st.order.length / PAGE));
    st.page = Math.min(st.page, pages - 1);
    tbody.textContent = "";
    st.order.slice(st.page * PAGE, (st.page + 1) * PAGE).forEach(function (r) {
      const tr = C.el("tr", null, r === st.selected ? "selected" : "");
      keys.forEach(function (k) {
        const td = C.el("td", C.fmt(value(k, r), 3), numeric[k] ? "num" : "");
        if (k === "outcome") td.style.color = data.outcomes[data.outcome[r]].color;
        tr.appendChild(td);
      });
      tr.dataset.row = String(r);
      tr.addEventListener("click", function () { select(r); });
      tbody.appendChild(tr);
    });
    $("page").textContent = "page " + (st.page + 1) + " of " + pages;
    $("count").textContent = st.order.length + " rows";
  }
  $("prev").addEventListener("click", function () { st.page = Math.max(0, st.page - 1); renderTable(); });
  $("next").addEventListener("click", function () { st.page += 1; renderTable(); });

  // ---- selects, legend, summary ---------------------------------------------------------------------
  const mapSup = $("map-sup"), tableSup = $("table-sup"), follower = $("map-follower");
  tableSup.appendChild(C.el("option", "all supervisors")).value = "";
  data.supervisors.forEach(function (s) {
    mapSup.appendChild(C.el("option", s)).value = s;
    tableSup.appendChild(C.el("option", s)).value = s;
  });
  data.starts.forEach(function (s, n) { follower.appendChild(C.el("option", "F" + s.k)).value = String(n); });
  mapSup.addEventListener("change", function () { st.sup = mapSup.value; drawMap(); });
  follower.addEventListener("change", function () { st.follower = +follower.value; drawMap(); });
  tableSup.addEventListener("change", function () { st.tableSup = tableSup.value; st.page = 0; sortRows(); renderTable(); });
  $("fit").addEventListener("click", function () { cam.fit(); });
  const legend = $("legend");
  data.outcomes.forEach(function (o, n) {
    if (n === 3 && data.outcome.indexOf(3) < 0) return;
    const s = C.el("span"), sw = C.el("span", null, "sq");
    sw.style.background = o.color; sw.style.borderRadius = "50%";
    s.appendChild(sw); s.appendChild(document.createTextNode(o.name)); legend.appendChild(s);
  });
  if (data.relative) legend.appendChild(C.el("span", "\u25B6 reference start"));

  $("title").textContent = "formation view: sweep " + data.title;
  const m = data.meta, parts = [];
  if (m.kind === "random") parts.push("random starts of " + m.scenario + ": " + m.trials + " trials, seed " + m.seed);
  else if (m.kind === "scenarios") parts.push(data.scenarios.length + " scenarios");
  parts.push(data.supervisors.join(", "));
  if (m.duration !== undefined && m.duration !== null) parts.push(m.duration + " s, dt " + m.dt + " s");
  if (m.D !== undefined && m.D !== null) parts.push("D " + m.D + " m, d " + m.d + " m");
  $("summary").textContent = parts.join(" \u00B7 ");

  const psBody = $("persup").querySelector("tbody");
  data.supervisors.forEach(function (s) {
    let n = 0, contact = 0, reached = 0, failed = 0;
    const md = [];
    for (let r = 0; r < R; r++) {
      if (cols.supervisor[r] !== s) continue;
      if (data.outcome[r] === 3) { failed++; continue; }
      n++;
      if (cols.contact[r]) contact++;
      if (cols.reached[r]) reached++;
      if (cols.min_distance[r] !== null) md.push(cols.min_distance[r]);
    }
    md.sort(function (a, b) { return a - b; });
    const med = md.length ? (md.length % 2 ? md[(md.length - 1) / 2] : (md[md.length / 2 - 1] + md[md.length / 2]) / 2)
                          : null;
    const tr = C.el("tr");
    [s, n, n ? C.fmt(contact / n, 3) : "", n ? C.fmt(reached / n, 3) : "", C.fmt(med, 2), failed]
      .forEach(function (v, j) { tr.appendChild(C.el("td", v, j ? "num" : "")); });
    tr.addEventListener("click", function () { st.sup = s; mapSup.value = s; drawMap(); });
    psBody.appendChild(tr);
  });

  window.formationView = {
    data: data,
    state: function () {
      return {
        supervisor: st.sup, follower: st.follower >= 0 ? data.starts[st.follower].k : null, view: cam.state(),
        points: mapRows().length, sort: { key: st.sortKey, dir: st.sortDir }, page: st.page,
        rows: st.order.slice(st.page * PAGE, (st.page + 1) * PAGE).map(function (r) {
          return { row: r, trial: cols.trial[r], supervisor: cols.supervisor[r] };
        }),
        selected: st.selected === null ? null : (function (r) {
          const c = commands(r);
          return { row: r, trial: cols.trial[r], supervisor: cols.supervisor[r], outcome: outcomeName(r),
                   command: c.replay, view_command: c.view, out: c.out };
        })(st.selected)
      };
    },
    select: select,
    setMap: function (sup, k) {
      st.sup = sup; mapSup.value = sup;
      data.starts.forEach(function (s, n) { if (s.k === k) { st.follower = n; follower.value = String(n); } });
      drawMap();
    },
    fit: function () { cam.fit(); }
  };

  window.addEventListener("resize", function () { drawMap(); });
  sortRows();
  renderTable();
  fitMap();
})();
