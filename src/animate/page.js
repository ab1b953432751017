// colift animation page: draws the scene's primitives (world coordinates, named styles) on
// one canvas per run, all runs on one clock, and the runs' plots with a cursor at that time.
// World to pixels as in raster.rs: s = H / (z1 - z0), px = (x - x0) s, py = (z1 - z) s; a
// style's width is width / 1000 * H pixels. Between two frames of a run the coordinates are
// interpolated linearly (every frame of a run has the same shapes); styles and text are the
// earlier frame's.
"use strict";
(function () {
  const scene = JSON.parse(document.getElementById("scene").textContent);
  const PANEL_H = 360;
  const RUN_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"];
  const DASHES = [[], [7, 4], [2, 3], [9, 3, 2, 3]];
  const styles = {};
  for (const [name, rgb, width] of scene.palette) {
    styles[name] = { colour: `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`, width: width };
  }
  const runColour = (i) => RUN_COLOURS[i % RUN_COLOURS.length];
  const v = scene.view;
  const aspect = (v.x[1] - v.x[0]) / (v.z[1] - v.z[0]);
  const state = { t: 0, playing: false, speed: 1, last: null };

  // ---- controls -------------------------------------------------------------------------
  document.getElementById("title").textContent = scene.title;
  document.title = scene.title;
  const play = document.getElementById("play");
  const slider = document.getElementById("slider");
  const speed = document.getElementById("speed");
  const clock = document.getElementById("clock");
  slider.max = String(scene.t_end);
  const events = document.getElementById("events");
  for (const e of scene.events) {
    const b = document.createElement("button");
    b.className = "event";
    b.textContent = e.text;
    b.addEventListener("click", () => seek(e.t));
    events.appendChild(b);
  }

  // ---- scene panels ---------------------------------------------------------------------
  const panels = document.getElementById("panels");
  const canvases = scene.runs.map((run, i) => {
    const fig = document.createElement("figure");
    const c = document.createElement("canvas");
    c.height = PANEL_H;
    c.width = Math.round(PANEL_H * aspect);
    c.className = "scene";
    c.dataset.run = run.label;
    const cap = document.createElement("figcaption");
    cap.textContent = run.label + (run.stopped ? " (stopped: " + run.stopped + ")" : "");
    cap.style.color = runColour(i);
    fig.appendChild(c);
    fig.appendChild(cap);
    panels.appendChild(fig);
    return c;
  });

  function transform(h) {
    const s = h / (v.z[1] - v.z[0]);
    return {
      s: s,
      h: h,
      px: (p) => [(p[0] - v.x[0]) * s, (v.z[1] - p[1]) * s],
      w: (style) => Math.max(1, Math.round((styles[style].width / 1000) * h)),
    };
  }

  function drawShapes(ctx, tr, shapes) {
    for (const sh of shapes) {
      const st = styles[sh.s];
      ctx.strokeStyle = st.colour;
      ctx.fillStyle = st.colour;
      ctx.lineWidth = tr.w(sh.s);
      ctx.lineCap = "round";
      if (sh.k === "line" || sh.k === "arrow" || sh.k === "marker") {
        let a, b;
        if (sh.k === "marker") {
          a = tr.px([sh.c[0] - sh.w, sh.c[1]]);
          b = tr.px([sh.c[0] + sh.w, sh.c[1]]);
        } else {
          a = tr.px(sh.a);
          b = tr.px(sh.b);
        }
        let end = b;
        let head = 0, ux = 0, uy = 0;
        if (sh.k === "arrow") {
          const dx = b[0] - a[0], dy = b[1] - a[1];
          const len = Math.max(1, Math.hypot(dx, dy));
          head = Math.min(4 * tr.w(sh.s), len);
          ux = dx / len; uy = dy / len;
          end = [b[0] - ux * head, b[1] - uy * head];
        }
        ctx.beginPath();
        ctx.moveTo(a[0], a[1]);
        ctx.lineTo(end[0], end[1]);
        ctx.stroke();
        if (sh.k === "arrow") {
          const half = head / 2;
          ctx.beginPath();
          ctx.moveTo(b[0], b[1]);
          ctx.lineTo(end[0] - uy * half, end[1] + ux * half);
          ctx.lineTo(end[0] + uy * half, end[1] - ux * half);
          ctx.closePath();
          ctx.fill();
        }
        if (sh.k === "marker") {
          const c = tr.px(sh.c), d = 2 * tr.w(sh.s) + 1;
          ctx.beginPath();
          ctx.moveTo(c[0] - d, c[1]);
          ctx.lineTo(c[0], c[1] - d);
          ctx.lineTo(c[0] + d, c[1]);
          ctx.lineTo(c[0], c[1] + d);
          ctx.closePath();
          ctx.fill();
        }
      } else if (sh.k === "disc") {
        const c = tr.px(sh.c);
        ctx.beginPath();
        ctx.arc(c[0], c[1], Math.max(2, Math.round(sh.r * tr.s)), 0, 2 * Math.PI);
        ctx.fill();
      } else if (sh.k === "rect") {
        const a = tr.px([sh.c[0] - sh.size[0] / 2, sh.c[1] + sh.size[1] / 2]);
        const b = tr.px([sh.c[0] + sh.size[0] / 2, sh.c[1] - sh.size[1] / 2]);
        ctx.fillRect(a[0], a[1], b[0] - a[0], b[1] - a[1]);
      } else if (sh.k === "text" && sh.text) {
        const a = tr.px(sh.at);
        ctx.font = Math.round((scene.text_size / 1000) * tr.h) + "px sans-serif";
        ctx.textBaseline = "top";
        ctx.fillText(sh.text, a[0], a[1]);
      }
    }
  }

  const lerp = (a, b, u) => a + (b - a) * u;
  const lerpP = (a, b, u) => [lerp(a[0], b[0], u), lerp(a[1], b[1], u)];

  // The shapes of `run` at time t: frame k (last with t_k <= t), coordinates interpolated
  // towards frame k + 1.
  function shapesAt(run, t) {
    const f = run.frames;
    if (f.length === 0) return [];
    let lo = 0, hi = f.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (f[mid].t <= t + 1e-9) lo = mid + 1; else hi = mid;
    }
    const k = Math.max(0, lo - 1);
    const a = f[k], b = f[k + 1];
    if (!b || t <= a.t) return a.shapes;
    const u = Math.min(1, (t - a.t) / (b.t - a.t));
    return a.shapes.map((s, i) => {
      const o = b.shapes[i];
      if (!o || o.k !== s.k) return s;
      const r = Object.assign({}, s);
      for (const key of ["a", "b", "c", "at"]) if (s[key]) r[key] = lerpP(s[key], o[key], u);
      return r;
    });
  }

  // ---- plots ----------------------------------------------------------------------------
  const L = scene.half_length;
  const plots = [
    { title: "ball x, m (beam ends at \u00b1L dashed; \u25bc the ball leaves the beam)", series: (r) => [r.x], clip: [-2.5 * L, 2.5 * L], guides: [-L, L], falls: true },
    { title: "altitudes z_i, m (references dashed)", series: (r) => r.z, refs: (r) => r.z_ref, clip: [v.z[0], v.z[1]] },
    { title: "lift deviations F_i, N (bounds dashed)", series: (r) => r.f, guides: [...new Set([...scene.bounds[0], ...scene.bounds[1]])], clip: [4 * Math.min(...scene.bounds[0]), 4 * Math.max(...scene.bounds[1])] },
  ];
  // Cable tensions, where the plant has cables under tension (the multibody plants).
  if (scene.runs.some((r) => r.tension && r.tension.length > 0)) {
    plots.push({ title: "cable tensions T_i, N (0 dashed: below it a cable would push)", series: (r) => r.tension || [], guides: [0] });
  }
  const plotBox = document.getElementById("plots");
  const PLOT_W = Math.max(640, Math.min(1100, canvases.reduce((s, c) => s + c.width + 16, 0)));
  const PLOT_H = 170;
  const M = { l: 52, r: 12, t: 22, b: 22 };
  const tEnd = scene.t_end > 0 ? scene.t_end : 1;
  const label = (v) => String(Math.round(v * 1000) / 1000);
  for (const p of plots) {
    p.canvas = document.createElement("canvas");
    p.canvas.width = PLOT_W;
    p.canvas.height = PLOT_H;
    p.canvas.className = "plot";
    plotBox.appendChild(p.canvas);
    let lo = Infinity, hi = -Infinity;
    for (const r of scene.runs) {
      for (const s of p.series(r).concat(p.refs ? p.refs(r) : [])) {
        for (let y of s) {
          if (p.clip) y = Math.max(p.clip[0], Math.min(p.clip[1], y));
          lo = Math.min(lo, y); hi = Math.max(hi, y);
        }
      }
    }
    for (const g of p.guides || []) { lo = Math.min(lo, g); hi = Math.max(hi, g); }
    if (!(hi > lo)) { lo -= 1; hi += 1; }
    const pad = 0.06 * (hi - lo);
    p.lo = lo - pad; p.hi = hi + pad;
    p.bg = document.createElement("canvas");
    p.bg.width = PLOT_W; p.bg.height = PLOT_H;
    drawPlotBackground(p);
  }
  function px(p, t) { return M.l + (t / tEnd) * (PLOT_W - M.l - M.r); }
  function py(p, y) { return M.t + ((p.hi - y) / (p.hi - p.lo)) * (PLOT_H - M.t - M.b); }
  function niceStep(span, n) {
    const raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const m of [1, 2, 5, 10]) if (m * mag >= raw) return m * mag;
    return 10 * mag;
  }
  function drawPlotBackground(p) {
    const ctx = p.bg.getContext("2d");
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, PLOT_W, PLOT_H);
    ctx.font = "12px sans-serif";
    ctx.fillStyle = "#222";
    ctx.textBaseline = "top";
    ctx.fillText(p.title, M.l, 4);
    ctx.strokeStyle = "#bbb";
    ctx.lineWidth = 1;
    ctx.strokeRect(M.l, M.t, PLOT_W - M.l - M.r, PLOT_H - M.t - M.b);
    ctx.textBaseline = "middle";
    ctx.textAlign = "right";
    const ys = niceStep(p.hi - p.lo, 4);
    for (let y = Math.ceil(p.lo / ys) * ys; y <= p.hi; y += ys) {
      ctx.fillText(label(y), M.l - 4, py(p, y));
      ctx.strokeStyle = "#eee";
      ctx.beginPath(); ctx.moveTo(M.l, py(p, y)); ctx.lineTo(PLOT_W - M.r, py(p, y)); ctx.stroke();
    }
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    const ts = niceStep(tEnd, 10);
    for (let t = 0; t <= tEnd + 1e-9; t += ts) ctx.fillText(label(t), px(p, t), PLOT_H - M.b + 3);
    ctx.textAlign = "left";
    ctx.setLineDash([3, 3]);
    ctx.strokeStyle = styles.event.colour;
    for (const e of scene.events) {
      ctx.beginPath(); ctx.moveTo(px(p, e.t), M.t); ctx.lineTo(px(p, e.t), PLOT_H - M.b); ctx.stroke();
    }
    ctx.strokeStyle = "#666";
    ctx.setLineDash([6, 4]);
    for (const g of p.guides || []) {
      ctx.beginPath(); ctx.moveTo(M.l, py(p, g)); ctx.lineTo(PLOT_W - M.r, py(p, g)); ctx.stroke();
    }
    ctx.save();
    ctx.beginPath();
    ctx.rect(M.l, M.t, PLOT_W - M.l - M.r, PLOT_H - M.t - M.b);
    ctx.clip();
    scene.runs.forEach((r, i) => {
      ctx.strokeStyle = runColour(i);
      const line = (ys, dash, width) => {
        ctx.setLineDash(dash);
        ctx.lineWidth = width;
        ctx.beginPath();
        ys.forEach((y, k) => {
          if (p.clip) y = Math.max(p.clip[0], Math.min(p.clip[1], y));
          const X = px(p, r.t[k]), Y = py(p, y);
          if (k === 0) ctx.moveTo(X, Y); else ctx.lineTo(X, Y);
        });
        ctx.stroke();
      };
      p.series(r).forEach((s, d) => line(s, DASHES[d % DASHES.length], 1.6));
      if (p.refs) p.refs(r).forEach((s) => line(s, [2, 4], 1));
      if (p.falls) {
        ctx.fillStyle = styles.ball_off.colour;
        for (const t of r.falls) {
          const X = px(p, t);
          ctx.beginPath(); ctx.moveTo(X - 5, M.t); ctx.lineTo(X + 5, M.t); ctx.lineTo(X, M.t + 8); ctx.closePath(); ctx.fill();
        }
      }
    });
    ctx.restore();
    ctx.setLineDash([]);
    // Legend: runs by colour; drones by dash where there are several series.
    ctx.textBaseline = "top";
    let x = PLOT_W - M.r - 4;
    ctx.textAlign = "right";
    const items = scene.runs.map((r, i) => [r.label, runColour(i)]).reverse();
    for (const [name, colour] of items) {
      ctx.fillStyle = colour;
      ctx.fillText(name, x, 4);
      x -= ctx.measureText(name).width + 14;
    }
    const drones = p.series(scene.runs[0]).length;
    if (drones > 1) {
      const names = ["solid", "dashed", "dotted", "dash-dot"];
      const text = Array.from({ length: drones }, (_, d) => (d + 1) + " " + names[d % names.length]).join(", ");
      ctx.fillStyle = "#444";
      ctx.fillText("drone " + text, x, 4);
    }
    ctx.textAlign = "left";
  }

  function valueAt(r, ys, t) {
    let lo = 0, hi = r.t.length;
    while (lo < hi) { const m = (lo + hi) >> 1; if (r.t[m] <= t + 1e-9) lo = m + 1; else hi = m; }
    const k = Math.max(0, lo - 1);
    if (k + 1 >= r.t.length || t <= r.t[k]) return ys[k];
    const u = (t - r.t[k]) / (r.t[k + 1] - r.t[k]);
    return lerp(ys[k], ys[k + 1], u);
  }

  function drawPlots(t) {
    for (const p of plots) {
      const ctx = p.canvas.getContext("2d");
      ctx.drawImage(p.bg, 0, 0);
      ctx.strokeStyle = "#000";
      ctx.lineWidth = 1;
      ctx.setLineDash([]);
      const X = px(p, t);
      ctx.beginPath(); ctx.moveTo(X, M.t); ctx.lineTo(X, PLOT_H - M.b); ctx.stroke();
      scene.runs.forEach((r, i) => {
        if (r.t.length === 0 || t > r.t[r.t.length - 1] + 1e-9) return;
        ctx.fillStyle = runColour(i);
        for (const s of p.series(r)) {
          let y = valueAt(r, s, t);
          if (p.clip) y = Math.max(p.clip[0], Math.min(p.clip[1], y));
          ctx.beginPath(); ctx.arc(X, py(p, y), 3.5, 0, 2 * Math.PI); ctx.fill();
        }
      });
    }
  }

  // ---- the clock ------------------------------------------------------------------------
  const drawn = [];
  function draw() {
    const t = state.t;
    scene.runs.forEach((run, i) => {
      const c = canvases[i];
      const ctx = c.getContext("2d");
      ctx.fillStyle = "#fff";
      ctx.fillRect(0, 0, c.width, c.height);
      const tr = transform(c.height);
      drawShapes(ctx, tr, scene.background);
      const shapes = shapesAt(run, t);
      drawShapes(ctx, tr, shapes);
      drawn[i] = shapes;
    });
    drawPlots(t);
    slider.value = String(t);
    clock.textContent = "t = " + t.toFixed(2) + " s";
    play.textContent = state.playing ? "Pause" : "Play";
  }

  function seek(t) {
    state.t = Math.max(0, Math.min(scene.t_end, Number(t)));
    draw();
  }

  function tick(now) {
    if (!state.playing) return;
    if (state.last !== null) {
      state.t += ((now - state.last) / 1000) * state.speed;
      if (state.t >= scene.t_end) { state.t = scene.t_end; state.playing = false; }
    }
    state.last = now;
    draw();
    if (state.playing) requestAnimationFrame(tick);
  }

  function setPlaying(on) {
    if (on && state.t >= scene.t_end) state.t = 0;
    state.playing = on;
    state.last = null;
    draw();
    if (on) requestAnimationFrame(tick);
  }

  play.addEventListener("click", () => setPlaying(!state.playing));
  speed.addEventListener("change", () => { state.speed = Number(speed.value); });
  slider.addEventListener("input", () => { state.playing = false; seek(slider.value); });
  document.addEventListener("keydown", (e) => {
    if (e.key === " " && e.target === document.body) { e.preventDefault(); setPlaying(!state.playing); }
  });
  for (const p of plots) {
    p.canvas.addEventListener("click", (e) => {
      const rect = p.canvas.getBoundingClientRect();
      const t = ((e.clientX - rect.left - M.l) / (PLOT_W - M.l - M.r)) * tEnd;
      state.playing = false;
      seek(t);
    });
  }
  state.speed = Number(speed.value);
  draw();

  // For tests and the console: the clock, and what each panel drew at it.
  window.colift = {
    scene: scene,
    time: () => state.t,
    playing: () => state.playing,
    seek: seek,
    play: () => setPlaying(true),
    pause: () => setPlaying(false),
    drawn: (i) => drawn[i],
    pixel: (i, p) => {
      const tr = transform(canvases[i].height);
      return tr.px(p);
    },
  };
})();
