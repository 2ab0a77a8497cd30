/* formation view: what the run and the sweep pages share (canvas sizing, a zoom-and-pan camera, time charts). */
(function () {
  "use strict";

  /** Size a canvas's backing store to its CSS box times the device pixel ratio; a context in CSS pixels. */
  function sizeCanvas(canvas) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, canvas.clientWidth), h = Math.max(1, canvas.clientHeight);
    const bw = Math.round(w * dpr), bh = Math.round(h * dpr);
    if (canvas.width !== bw || canvas.height !== bh) { canvas.width = bw; canvas.height = bh; }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    return { ctx: ctx, w: w, h: h, dpr: dpr };
  }

  /** 1, 2 or 5 times a power of ten, at least ``raw``. */
  function niceStep(raw) {
    if (!(raw > 0) || !isFinite(raw)) return 1;
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10) * p;
  }

  function fmt(x, digits) {
    if (x === null || x === undefined || (typeof x === "number" && !isFinite(x))) return "";
    if (typeof x === "boolean") return x ? "true" : "false";
    if (typeof x !== "number") return String(x);
    if (Number.isInteger(x)) return String(x);
    return x.toFixed(digits === undefined ? 3 : digits);
  }

  /** As Python's shlex.quote: a word the shell reads back unchanged. */
  function shQuote(s) {
    s = String(s);
    if (s === "") return "''";
    if (!/[^\w@%+=:,./-]/.test(s)) return s;
    return "'" + s.replace(/'/g, "'\"'\"'") + "'";
  }

  /** Index of the last of the sorted ``arr`` at or before ``x`` (0 if none). */
  function indexAtOrBefore(arr, x) {
    let lo = 0, hi = arr.length - 1;
    if (x <= arr[0]) return 0;
    if (x >= arr[hi]) return hi;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (arr[mid] <= x) lo = mid; else hi = mid;
    }
    return lo;
  }

  /** Index of the element of the sorted ``arr`` nearest to ``x``. */
  function nearestIndex(arr, x) {
    const i = indexAtOrBefore(arr, x);
    if (i + 1 < arr.length && Math.abs(arr[i + 1] - x) < Math.abs(x - arr[i])) return i + 1;
    return i;
  }

  /**
   * World (metres, y up) to canvas CSS pixels: px = w/2 + (x - cx) * scale, py = h/2 - (y - cy) * scale.
   * The wheel zooms about the pointer, a drag pans, a double click fits; a click that did not drag calls onClick.
   */
  function Camera(canvas, redraw, onClick) {
    this.canvas = canvas; this.redraw = redraw; this.onClick = onClick || null;
    this.scale = 1; this.cx = 0; this.cy = 0; this.w = 1; this.h = 1; this.dpr = 1;
    this.box = null; this.version = 0;
    const cam = this;
    let drag = null;
    canvas.addEventListener("wheel", function (e) {
      e.preventDefault();
      const r = canvas.getBoundingClientRect();
      cam.zoomAt(e.clientX - r.left, e.clientY - r.top, Math.exp(-e.deltaY * 0.0015));
    }, { passive: false });
    canvas.addEventListener("pointerdown", function (e) {
      if (e.button !== 0) return;
      drag = { x: e.clientX, y: e.clientY, moved: 0 };
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener("pointermove", function (e) {
      if (!drag) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      drag.moved += Math.abs(dx) + Math.abs(dy);
      drag.x = e.clientX; drag.y = e.clientY;
      if (drag.moved > 3) { canvas.classList.add("dragging"); cam.panBy(dx, dy); }
    });
    canvas.addEventListener("pointerup", function (e) {
      if (!drag) return;
      const moved = drag.moved;
      drag = null;
      canvas.classList.remove("dragging");
      if (moved <= 3 && cam.onClick) {
        const r = canvas.getBoundingClientRect();
        cam.onClick(e.clientX - r.left, e.clientY - r.top);
      }
    });
    canvas.addEventListener("dblclick", function () { cam.fit(); });
  }
  Camera.prototype.resize = function () {
    const s = sizeCanvas(this.canvas);
    if (s.w !== this.w || s.h !== this.h) this.version++;
    this.w = s.w; this.h = s.h; this.dpr = s.dpr;
    return s.ctx;
  };
  Camera.prototype.toPx = function (x, y) {
    return [this.w / 2 + (x - this.cx) * this.scale, this.h / 2 - (y - this.cy) * this.scale];
  };
  Camera.prototype.toWorld = function (px, py) {
    return [this.cx + (px - this.w / 2) / this.scale, this.cy - (py - this.h / 2) / this.scale];
  };
  /** Fit the box [xmin, xmax] x [ymin, ymax] (the last one given when called without arguments). */
  Camera.prototype.fit = function (xmin, xmax, ymin, ymax) {
    if (xmin !== undefined) this.box = [xmin, xmax, ymin, ymax];
    if (!this.box) return;
    this.resize();
    const b = this.box;
    const bw = Math.max(b[1] - b[0], 1e-9), bh = Math.max(b[3] - b[2], 1e-9);
    this.scale = 0.92 * Math.min(this.w / bw, this.h / bh);
    this.cx = (b[0] + b[1]) / 2; this.cy = (b[2] + b[3]) / 2;
    this.version++;
    this.redraw();
  };
  Camera.prototype.zoomAt = function (px, py, factor) {
    const wp = this.toWorld(px, py);
    this.scale = Math.min(Math.max(this.scale * factor, 1e-6), 1e7);
    this.cx = wp[0] - (px - this.w / 2) / this.scale;
    this.cy = wp[1] + (py - this.h / 2) / this.scale;
    this.version++;
    this.redraw();
  };
  Camera.prototype.panBy = function (dx, dy) {
    this.cx -= dx / this.scale; this.cy += dy / this.scale;
    this.version++;
    this.redraw();
  };
  Camera.prototype.state = function () {
    return { scale: this.scale, cx: this.cx, cy: this.cy, width: this.w, height: this.h, dpr: this.dpr };
  };

  /** A light metre grid with labels, under everything else. */
  function drawGrid(ctx, cam) {
    const step = niceStep(70 / cam.scale);
    const w0 = cam.toWorld(0, cam.h), w1 = cam.toWorld(cam.w, 0);
    ctx.save();
    ctx.strokeStyle = "#ececec"; ctx.lineWidth = 1; ctx.fillStyle = "#999"; ctx.font = "10px system-ui, sans-serif";
    ctx.beginPath();
    for (let x = Math.ceil(w0[0] / step) * step; x <= w1[0]; x += step) {
      const p = cam.toPx(x, 0)[0];
      ctx.moveTo(p, 0); ctx.lineTo(p, cam.h);
    }
    for (let y = Math.ceil(w0[1] / step) * step; y <= w1[1]; y += step) {
      const p = cam.toPx(0, y)[1];
      ctx.moveTo(0, p); ctx.lineTo(cam.w, p);
    }
    ctx.stroke();
    for (let x = Math.ceil(w0[0] / step) * step; x <= w1[0]; x += step) {  // not over the y labels
      const p = cam.toPx(x, 0)[0];
      if (p > 44) ctx.fillText(+x.toPrecision(6) + " m", p + 2, cam.h - 3);
    }
    for (let y = Math.ceil(w0[1] / step) * step; y <= w1[1]; y += step) {  // nor these over the x labels
      const p = cam.toPx(0, y)[1];
      if (p < cam.h - 14) ctx.fillText(+y.toPrecision(6) + " m", 2, p - 2);
    }
    ctx.restore();
  }

  /**
   * A chart over time: series (values at each time), horizontal lines, shaded bands, ticks at event times, and a
   * cursor. A click or drag picks a time (onPick). Everything but the cursor is drawn once per size.
   */
  function TimeChart(canvas, opts) {
    this.canvas = canvas; this.o = opts; this.cache = null; this.key = "";
    this.left = 52; this.right = 8; this.top = 14; this.bottom = 20;
    const ch = this;
    let down = false;
    function pick(e) {
      const r = canvas.getBoundingClientRect();
      if (opts.onPick) opts.onPick(ch.timeAt(e.clientX - r.left));
    }
    canvas.addEventListener("pointerdown", function (e) { down = true; canvas.setPointerCapture(e.pointerId); pick(e); });
    canvas.addEventListener("pointermove", function (e) { if (down) pick(e); });
    canvas.addEventListener("pointerup", function () { down = false; });
    const t = opts.t;
    this.t0 = t[0]; this.t1 = t[t.length - 1] > t[0] ? t[t.length - 1] : t[0] + 1;
    let lo = Infinity, hi = -Infinity;
    (opts.series || []).forEach(function (s) {
      for (let i = 0; i < s.values.length; i++) {
        const v = s.values[i];
        if (v === null) continue;
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    });
    (opts.hlines || []).forEach(function (l) { if (l.y < lo) lo = l.y; if (l.y > hi) hi = l.y; });
    if (opts.zero) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const pad = 0.06 * (hi - lo);
    this.y0 = lo - pad; this.y1 = hi + pad;
  }
  TimeChart.prototype.xOf = function (t) {
    return this.left + (t - this.t0) / (this.t1 - this.t0) * (this.w - this.left - this.right);
  };
  TimeChart.prototype.yOf = function (v) {
    return this.top + (this.y1 - v) / (this.y1 - this.y0) * (this.h - this.top - this.bottom);
  };
  TimeChart.prototype.timeAt = function (px) {
    const f = (px - this.left) / (this.w - this.left - this.right);
    return this.t0 + Math.min(Math.max(f, 0), 1) * (this.t1 - this.t0);
  };
  TimeChart.prototype.geometry = function () {
    return { left: this.left, right: this.w - this.right, top: this.top, bottom: this.h - this.bottom,
             t0: this.t0, t1: this.t1, y0: this.y0, y1: this.y1, width: this.w, height: this.h };
  };
  TimeChart.prototype.drawStatic = function (ctx) {
    const o = this.o, ch = this, t = o.t;
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, this.w, this.h);
    const L = this.left, R = this.w - this.right, T = this.top, B = this.h - this.bottom;
    (o.bands || []).forEach(function (b) {
      ctx.fillStyle = b.color;
      const x0 = ch.xOf(b.t0), x1 = Math.max(ch.xOf(b.t1), x0 + 2);
      ctx.fillRect(x0, T, x1 - x0, B - T);
    });
    ctx.strokeStyle = "#ddd"; ctx.lineWidth = 1; ctx.fillStyle = "#777"; ctx.font = "10px system-ui, sans-serif";
    const ys = niceStep((this.y1 - this.y0) / 5);
    ctx.beginPath();
    for (let v = Math.ceil(this.y0 / ys) * ys; v <= this.y1; v += ys) {
      ctx.moveTo(L, this.yOf(v)); ctx.lineTo(R, this.yOf(v));
      ctx.fillText(+v.toPrecision(6), 2, this.yOf(v) + 3);
    }
    const ts = niceStep((this.t1 - this.t0) / 8);
    for (let s = Math.ceil(this.t0 / ts) * ts; s <= this.t1; s += ts) {
      ctx.moveTo(this.xOf(s), T); ctx.lineTo(this.xOf(s), B);
      if (this.xOf(s) + 40 < this.w) ctx.fillText(+s.toPrecision(6) + " s", this.xOf(s) + 2, this.h - 6);
    }
    ctx.stroke();
    (o.ticks || []).forEach(function (k) {
      ctx.strokeStyle = k.color; ctx.globalAlpha = 0.7; ctx.beginPath();
      ctx.moveTo(ch.xOf(k.t), T); ctx.lineTo(ch.xOf(k.t), T + 7); ctx.stroke(); ctx.globalAlpha = 1;
    });
    (o.hlines || []).forEach(function (l, n) {
      ctx.strokeStyle = l.color; ctx.setLineDash(l.dash || []); ctx.lineWidth = 1.2; ctx.beginPath();
      ctx.moveTo(L, ch.yOf(l.y)); ctx.lineTo(R, ch.yOf(l.y)); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = l.color; ctx.fillText(l.label || "", R - 110 - 120 * n, ch.yOf(l.y) - 3);
    });
    ctx.save(); ctx.beginPath(); ctx.rect(L, T, R - L, B - T); ctx.clip();
    const cols = Math.max(1, Math.round(R - L));
    (o.series || []).forEach(function (s) {
      ctx.strokeStyle = s.color; ctx.lineWidth = s.width || 1.2; ctx.setLineDash(s.dash || []);
      ctx.beginPath();
      const n = s.values.length;
      if (n > 4 * cols) {  // one min-max bar per pixel column
        let col = -1, mn = 0, mx = 0;
        for (let i = 0; i <= n; i++) {
          const c = i < n ? Math.floor(ch.xOf(t[i])) : -2, v = i < n ? s.values[i] : null;
          if (c !== col || i === n) {
            if (col >= 0) { ctx.moveTo(col + 0.5, ch.yOf(mn)); ctx.lineTo(col + 0.5, ch.yOf(mx) - 0.5); }
            col = c; mn = v; mx = v;
          } else if (v !== null) { if (v < mn) mn = v; if (v > mx) mx = v; }
        }
      } else {
        let pen = false;
        for (let i = 0; i < n; i++) {
          const v = s.values[i];
          if (v === null) { pen = false; continue; }
          if (pen) ctx.lineTo(ch.xOf(t[i]), ch.yOf(v)); else ctx.moveTo(ch.xOf(t[i]), ch.yOf(v));
          pen = true;
        }
      }
      ctx.stroke(); ctx.setLineDash([]);
    });
    ctx.restore();
    ctx.strokeStyle = "#bbb"; ctx.strokeRect(L, T, R - L, B - T);
    ctx.fillStyle = "#333"; ctx.font = "11px system-ui, sans-serif"; ctx.fillText(o.title || "", L + 4, T - 3);
  };
  TimeChart.prototype.draw = function (cursorT) {
    const s = sizeCanvas(this.canvas);
    this.w = s.w; this.h = s.h;
    const key = s.w + "x" + s.h + "@" + s.dpr;
    if (this.key !== key) {
      this.cache = document.createElement("canvas");
      this.cache.width = this.canvas.width; this.cache.height = this.canvas.height;
      const c = this.cache.getContext("2d");
      c.setTransform(s.dpr, 0, 0, s.dpr, 0, 0);
      this.drawStatic(c);
      this.key = key;
    }
    s.ctx.setTransform(1, 0, 0, 1, 0, 0);
    s.ctx.drawImage(this.cache, 0, 0);
    s.ctx.setTransform(s.dpr, 0, 0, s.dpr, 0, 0);
    const x = this.xOf(cursorT);
    s.ctx.strokeStyle = "#111"; s.ctx.lineWidth = 1.5; s.ctx.beginPath();
    s.ctx.moveTo(x, this.top); s.ctx.lineTo(x, this.h - this.bottom); s.ctx.stroke();
  };

  /** An element with text (never HTML: names come from users' files). */
  function el(tag, text, cls) {
    const e = document.createElement(tag);
    if (text !== undefined && text !== null) e.textContent = String(text);
    if (cls) e.className = cls;
    return e;
  }

  window.formationCommon = {
    sizeCanvas: sizeCanvas, niceStep: niceStep, fmt: fmt, shQuote: shQuote, indexAtOrBefore: indexAtOrBefore,
    nearestIndex: nearestIndex, Camera: Camera, drawGrid: drawGrid, TimeChart: TimeChart, el: el,
    data: function () { return JSON.parse(document.getElementById("formation-data").textContent); }
  };
})();
