// rtctl live view: frames from /events (Server-Sent Events), keys to /key. No external assets.
"use strict";

(function () {
  const CUBE_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
                       "#e377c2", "#17becf"];
  const WEIGHTS = [
    ["w_g", "#1565c0", []], ["w_g_prime", "#1565c0", [6, 4]],
    ["w_tr", "#ef6c00", []], ["w_tr_prime", "#ef6c00", [6, 4]],
  ];
  const WEIGHT_NAMES = { w_g: "w_g", w_g_prime: "w_g'", w_tr: "w_tr", w_tr_prime: "w_tr'" };
  // the paper's six buttons (KeyboardEvent.key), Space = stop, q = quit (hil.human.keys)
  const KEYS = new Set(["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "a", "z", " ", "q"]);
  const CUBE = 0.06; // [m]
  const WINDOW_S = 30; // the rolling plots' span [s]
  const PLOT_EVERY_MS = 200; // the rolling plots are redrawn at 5 Hz (the scene at every frame)

  const state = { frames: 0, last: null, posted: 0, renewed: 0, postErrors: 0, series: [],
                  trialKey: null, plotted: -1e9 };
  window.rtView = state;
  const held = new Set();
  const $ = (id) => document.getElementById(id);

  // -- canvases -------------------------------------------------------------------------------
  function setup(id) {
    const c = $(id);
    const w = c.width, h = c.height, r = window.devicePixelRatio || 1;
    c.width = w * r; c.height = h * r; c.style.width = w + "px"; c.style.height = h + "px";
    const ctx = c.getContext("2d");
    ctx.scale(r, r);
    return { ctx, w, h, r };
  }
  // what never changes (grid, table, base) drawn once, copied in each frame
  function background(c, draw) {
    const bg = document.createElement("canvas");
    bg.width = c.w * c.r; bg.height = c.h * c.r;
    const ctx = bg.getContext("2d");
    ctx.scale(c.r, c.r);
    draw(ctx);
    return bg;
  }
  const top = setup("top"), side = setup("side");
  const beliefPlot = setup("beliefPlot"), weightPlot = setup("weightPlot");

  // top view: x up the screen (away from the base), y to the left
  const TOP = { x0: -0.17, x1: 0.93, y0: -0.52, y1: 0.52 };
  function topMap(c) {
    const s = Math.min(c.w / (TOP.y1 - TOP.y0), c.h / (TOP.x1 - TOP.x0));
    const cx = c.w / 2, by = c.h - (0 - TOP.x0) * s;
    return { s, p: (x, y) => [cx - y * s, by - x * s],
             rot: (th) => Math.atan2(-Math.cos(th), -Math.sin(th)) };
  }
  // side view: x to the right, z up
  const SIDE = { x0: -0.17, x1: 0.93, z0: -0.04, z1: 1.02 };
  function sideMap(c) {
    const s = Math.min(c.w / (SIDE.x1 - SIDE.x0), c.h / (SIDE.z1 - SIDE.z0));
    const ox = (c.w - (SIDE.x1 - SIDE.x0) * s) / 2;
    return { s, p: (x, z) => [ox + (x - SIDE.x0) * s, c.h - (z - SIDE.z0) * s],
             rot: (th) => -th };
  }

  function line(ctx, pts, color, width, dash) {
    if (!pts || pts.length < 2) return;
    ctx.save();
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash || []);
    ctx.lineJoin = "round"; ctx.lineCap = "round";
    ctx.beginPath();
    pts.forEach((q, i) => (i ? ctx.lineTo(q[0], q[1]) : ctx.moveTo(q[0], q[1])));
    ctx.stroke();
    ctx.restore();
  }
  function dot(ctx, q, r, color) {
    ctx.beginPath(); ctx.arc(q[0], q[1], r, 0, 2 * Math.PI); ctx.fillStyle = color; ctx.fill();
  }
  function arrow(ctx, a, b, color) {
    const dx = b[0] - a[0], dy = b[1] - a[1], n = Math.hypot(dx, dy);
    if (n < 3) return;
    line(ctx, [a, b], color, 2.5);
    const ux = dx / n, uy = dy / n, h = 8;
    ctx.beginPath();
    ctx.moveTo(b[0], b[1]);
    ctx.lineTo(b[0] - h * ux + 0.5 * h * uy, b[1] - h * uy - 0.5 * h * ux);
    ctx.lineTo(b[0] - h * ux - 0.5 * h * uy, b[1] - h * uy + 0.5 * h * ux);
    ctx.closePath(); ctx.fillStyle = color; ctx.fill();
  }
  // the union of the 1-sigma ellipses: one path, filled once (uniform shade)
  function spread(ctx, m, pred, ell, i, j) {
    if (!pred || !ell) return;
    ctx.save();
    ctx.beginPath();
    pred.forEach((pt, k) => {
      const e = ell[k];
      if (!e || e[0] === null) return;
      const q = m.p(pt[i], pt[j]), rot = m.rot(e[2]);
      const rx = Math.max(e[0] * m.s, 1), ry = Math.max(e[1] * m.s, 1);
      ctx.moveTo(q[0] + rx * Math.cos(rot), q[1] + rx * Math.sin(rot));
      ctx.ellipse(q[0], q[1], rx, ry, rot, 0, 2 * Math.PI);
    });
    ctx.fillStyle = "rgba(211, 47, 47, 0.22)";
    ctx.fill("nonzero");
    ctx.restore();
  }
  function grid(ctx, c, m, a0, a1, b0, b1, swap) {
    ctx.save();
    ctx.strokeStyle = "#eceef2"; ctx.lineWidth = 1;
    for (let v = Math.ceil(a0 * 10) / 10; v <= a1; v += 0.1) {
      const p0 = swap ? m.p(b0, v) : m.p(v, b0), p1 = swap ? m.p(b1, v) : m.p(v, b1);
      line(ctx, [p0, p1], Math.abs(v) < 1e-9 ? "#cfd3dc" : "#eceef2", 1);
    }
    for (let v = Math.ceil(b0 * 10) / 10; v <= b1; v += 0.1) {
      const p0 = swap ? m.p(v, a0) : m.p(a0, v), p1 = swap ? m.p(v, a1) : m.p(a1, v);
      line(ctx, [p0, p1], Math.abs(v) < 1e-9 ? "#cfd3dc" : "#eceef2", 1);
    }
    ctx.restore();
  }
  function label(ctx, text, q, color) {
    ctx.fillStyle = color || "#6b7385"; ctx.font = "11px system-ui, sans-serif";
    ctx.fillText(text, q[0], q[1]);
  }

  const topBg = background(top, (ctx) => {
    const c = top, m = topMap(c);
    grid(ctx, c, m, TOP.x0, TOP.x1, TOP.y0, TOP.y1, false);
    // the table region cubes are placed in
    const t0 = m.p(0.9, 0.4), t1 = m.p(0.1, -0.4);
    ctx.fillStyle = "rgba(120, 144, 156, 0.08)";
    ctx.fillRect(t0[0], t0[1], t1[0] - t0[0], t1[1] - t0[1]);
    dot(ctx, m.p(0, 0), 0.07 * m.s, "#b0b7c3");
    label(ctx, "base", [m.p(0, 0)[0] - 12, m.p(0, 0)[1] + 0.07 * m.s + 12]);
    const xa = m.p(0.12, 0), ya = m.p(0, 0.12), o = m.p(0, 0);
    arrow(ctx, o, xa, "#9aa1ad"); arrow(ctx, o, ya, "#9aa1ad");
    label(ctx, "x", [xa[0] + 4, xa[1]]); label(ctx, "y", [ya[0] - 10, ya[1] - 4]);
  });
  const sideBg = background(side, (ctx) => {
    const c = side, m = sideMap(c);
    grid(ctx, c, m, SIDE.x0, SIDE.x1, 0, SIDE.z1, false);
    const a = m.p(SIDE.x0, 0.005), b = m.p(SIDE.x1, SIDE.z0);
    ctx.fillStyle = "#e3e6eb"; ctx.fillRect(a[0], a[1], b[0] - a[0], b[1] - a[1]);
  });

  function drawTop(f) {
    const c = top, ctx = c.ctx, m = topMap(c);
    ctx.clearRect(0, 0, c.w, c.h);
    ctx.drawImage(topBg, 0, 0, c.w, c.h);
    obstacles(ctx, m, f, 0, 1);
    cubes(ctx, m, f, 0, 1, true);
    line(ctx, (f.path || []).map((p) => m.p(p[0], p[1])), "#2e7d32", 2.5);
    spread(ctx, m, f.prediction, f.ell_xy, 0, 1);
    if (f.prediction) {
      const pts = f.prediction.map((p) => m.p(p[0], p[1]));
      line(ctx, pts, "#d32f2f", 2.5, [5, 3]);
      pts.forEach((q) => dot(ctx, q, 2, "#d32f2f"));
    }
    arm(ctx, m, f, 0, 1);
    inputArrows(ctx, m, f, 0, 1);
  }

  function drawSide(f) {
    const c = side, ctx = c.ctx, m = sideMap(c);
    ctx.clearRect(0, 0, c.w, c.h);
    ctx.drawImage(sideBg, 0, 0, c.w, c.h);
    obstacles(ctx, m, f, 0, 2);
    cubes(ctx, m, f, 0, 2, false);
    line(ctx, (f.path || []).map((p) => m.p(p[0], p[2])), "#2e7d32", 2.5);
    spread(ctx, m, f.prediction, f.ell_xz, 0, 2);
    if (f.prediction) {
      const pts = f.prediction.map((p) => m.p(p[0], p[2]));
      line(ctx, pts, "#d32f2f", 2.5, [5, 3]);
      pts.forEach((q) => dot(ctx, q, 2, "#d32f2f"));
    }
    arm(ctx, m, f, 0, 2);
    inputArrows(ctx, m, f, 0, 2);
  }

  // the scene's boxes, each a [lower, upper] corner pair, in the projection (i, j)
  function obstacles(ctx, m, f, i, j) {
    (f.obstacles || []).forEach((bx) => {
      const q0 = m.p(bx[0][i], bx[0][j]), q1 = m.p(bx[1][i], bx[1][j]);
      const x = Math.min(q0[0], q1[0]), y = Math.min(q0[1], q1[1]);
      ctx.save();
      ctx.fillStyle = "#8c7355"; ctx.globalAlpha = 0.5;
      ctx.fillRect(x, y, Math.abs(q1[0] - q0[0]), Math.abs(q1[1] - q0[1]));
      ctx.restore();
    });
  }

  function cubes(ctx, m, f, i, j, named) {
    (f.cubes || []).forEach((cb, k) => {
      const on = f.present.includes(k);
      const p = f.probs ? f.probs[k] || 0 : 0;
      const h = CUBE / 2, color = CUBE_COLORS[k % CUBE_COLORS.length];
      const q0 = m.p(cb[i] + h, cb[j] + h), q1 = m.p(cb[i] - h, cb[j] - h);
      const x = Math.min(q0[0], q1[0]), y = Math.min(q0[1], q1[1]);
      const w = Math.abs(q1[0] - q0[0]), hh = Math.abs(q1[1] - q0[1]);
      ctx.save();
      ctx.globalAlpha = on ? 0.2 + 0.8 * p : 0.12;
      ctx.fillStyle = color; ctx.fillRect(x, y, w, hh);
      ctx.globalAlpha = on ? 1 : 0.3;
      ctx.strokeStyle = color; ctx.lineWidth = 2; ctx.strokeRect(x, y, w, hh);
      if (k === f.goal || k === f.target) {
        ctx.setLineDash(k === f.goal ? [] : [4, 3]); ctx.strokeStyle = "#1d2330";
        ctx.strokeRect(x - 5, y - 5, w + 10, hh + 10);
      }
      ctx.restore();
      if (named) label(ctx, String(k), [x + w + 8, y + hh / 2 + 4], color);
    });
  }

  function arm(ctx, m, f, i, j) {
    if (!f.links) return;
    const pts = f.links.map((p) => m.p(p[i], p[j]));
    line(ctx, pts, "#455a64", 9);
    line(ctx, pts, "#90a4ae", 5);
    pts.slice(0, -1).forEach((q) => dot(ctx, q, 4.5, "#37474f"));
    if (f.gripper) line(ctx, f.gripper.map((p) => m.p(p[i], p[j])), "#37474f", 3.5);
    if (f.x) dot(ctx, m.p(f.x[i], f.x[j]), 5, "#1565c0");
  }

  function inputArrows(ctx, m, f, i, j) {
    if (!f.x) return;
    const o = m.p(f.x[i], f.x[j]), k = 1.6; // 0.1 m/s is drawn 16 cm long
    if (f.twist) {
      const v = f.twist;
      arrow(ctx, o, m.p(f.x[i] + k * v[i], f.x[j] + k * v[j]), "#ef6c00");
    }
  }

  // -- rolling plots --------------------------------------------------------------------------
  function plot(c, series, lines, ymax) {
    const ctx = c.ctx, L = 34, R = 8, T = 8, B = 20;
    ctx.clearRect(0, 0, c.w, c.h);
    const tNow = series.length ? series[series.length - 1].t : 0;
    const t1 = Math.max(tNow, 10), t0 = Math.max(0, t1 - WINDOW_S);
    const X = (t) => L + ((t - t0) / (t1 - t0)) * (c.w - L - R);
    const Y = (v) => c.h - B - (v / ymax) * (c.h - T - B);
    ctx.strokeStyle = "#d9dce3"; ctx.lineWidth = 1;
    ctx.strokeRect(L, T, c.w - L - R, c.h - T - B);
    ctx.fillStyle = "#6b7385"; ctx.font = "10px system-ui, sans-serif";
    for (const v of [0, 0.5, 1]) {
      const y = Y(v * ymax);
      line(ctx, [[L, y], [c.w - R, y]], "#eceef2", 1);
      ctx.fillText((v * ymax).toFixed(1), 6, y + 3);
    }
    const step = t1 - t0 > 20 ? 5 : 2;
    for (let t = Math.ceil(t0 / step) * step; t <= t1; t += step) {
      ctx.fillText(t.toFixed(0) + " s", X(t) - 8, c.h - 5);
    }
    const shown = series.filter((s) => s.t >= t0);
    lines.forEach(([get, color, dash]) => {
      const pts = [];
      shown.forEach((s) => { const v = get(s); if (v !== null) pts.push([X(s.t), Y(v)]); });
      line(ctx, pts, color, 2, dash);
    });
  }

  function drawPlots(f) {
    const n = (f.cubes || []).length;
    const bl = [];
    for (let k = 0; k < n; k++) {
      bl.push([(s) => (s.present.includes(k) ? s.probs[k] : null),
               CUBE_COLORS[k % CUBE_COLORS.length], []]);
    }
    plot(beliefPlot, state.series, bl, 1);
    const ymax = Math.max(1, ...state.series.map((s) => Math.max(...Object.values(s.w))));
    plot(weightPlot, state.series, WEIGHTS.map(([k, c, d]) => [(s) => s.w[k], c, d]), ymax);
  }

  // -- panels ---------------------------------------------------------------------------------
  function bars(f) {
    const box = $("bars"), n = (f.cubes || []).length;
    if (box.children.length !== n) {
      box.textContent = "";
      for (let k = 0; k < n; k++) {
        const row = document.createElement("div");
        row.className = "bar"; row.dataset.cube = String(k);
        row.innerHTML = '<span class="name"></span><span class="track"><span class="fill">' +
          "</span></span><span class=\"val\"></span>";
        row.querySelector(".name").textContent = "cube " + k;
        row.querySelector(".fill").style.background = CUBE_COLORS[k % CUBE_COLORS.length];
        row.querySelector(".fill").style.display = "block";
        box.appendChild(row);
      }
    }
    for (let k = 0; k < n; k++) {
      const row = box.children[k], p = f.probs ? f.probs[k] || 0 : 0;
      if (row.dataset.p !== p.toFixed(4)) {
        row.dataset.p = p.toFixed(4);
        row.querySelector(".fill").style.width = (100 * p).toFixed(1) + "%";
        setText(row.querySelector(".val"), p.toFixed(2));
      }
      row.classList.toggle("gone", !f.present.includes(k));
      row.classList.toggle("goal", k === f.goal);
    }
  }

  // DOM writes only when something changed (each write costs the browser a layout and a paint)
  function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
  const fmt = (v, d) => (v === null || v === undefined ? "-" : v.toFixed(d));
  function buttonsText(u) {
    if (!u) return "-";
    const names = ["x", "y", "z"], out = [];
    u.forEach((v, i) => { if (v > 0) out.push("+" + names[i]); if (v < 0) out.push("-" + names[i]); });
    return out.length ? out.join(" ") : "none";
  }
  function facts(f) {
    setText($("mode"), f.mode.toUpperCase());
    setText($("robot"), f.robot_mode);
    setText($("status"), f.done ? "session over" : f.status + (f.fault ? " (" + f.fault + ")" : ""));
    setText($("round"), String(f.round + 1));
    setText($("trial"), String(f.trial + 1));
    setText($("time"), fmt(f.trial_t, 1) + " s");
    let goal = f.goal === null ? "-" : "cube " + f.goal;
    if (f.target !== null && f.target !== f.goal) goal += " \u2192 cube " + f.target;
    setText($("goal"), goal);
    const ee = $("ee");
    if (f.x) {
      setText(ee, f.x.map((v) => v.toFixed(3)).join(", ") + " m");
      ee.dataset.x = String(f.x[0]); ee.dataset.y = String(f.x[1]); ee.dataset.z = String(f.x[2]);
    }
    setText($("user"), buttonsText(f.user));
    setText($("twist"), f.twist ? "(" + f.twist.map((v) => fmt(v, 3)).join(", ") + ") m/s" : "-");
    const down = new Set([...held, ...(f.keys || []).map((k) => (k.length === 1 ? k.toLowerCase() : k))]);
    document.querySelectorAll(".key").forEach((el) => el.classList.toggle("down", down.has(el.dataset.key)));
  }

  function weightLegend() {
    const box = $("weightLegend");
    WEIGHTS.forEach(([k, c, d]) => {
      const s = document.createElement("span"), i = document.createElement("i");
      i.style.background = d.length ? "repeating-linear-gradient(90deg," + c + " 0 5px, transparent 5px 8px)" : c;
      s.appendChild(i); s.appendChild(document.createTextNode(WEIGHT_NAMES[k]));
      box.appendChild(s);
    });
  }

  // the page draws at most HZ frames a second (?hz=N in the address; default 20): a frame that
  // comes sooner waits for its turn, and a newer one replaces it meanwhile
  const HZ = Math.min(Math.max(parseFloat(new URLSearchParams(location.search).get("hz")) || 20, 1), 60);
  let pending = null, timer = null, drawnAt = -1e9;
  function arrive(f) {
    pending = f;
    if (timer !== null) return;
    const wait = Math.max(0, drawnAt + 1000 / HZ - performance.now());
    timer = setTimeout(() => { timer = null; drawnAt = performance.now(); take(pending); }, wait);
  }

  function take(f) {
    const key = f.round + "/" + f.trial;
    const prev = state.series.length ? state.series[state.series.length - 1] : null;
    if (key !== state.trialKey || (prev && f.trial_t < prev.t)) {
      state.series = []; state.trialKey = key;
    }
    state.series.push({ t: f.trial_t, probs: f.probs || [], present: f.present, w: f.weights });
    if (state.series.length > 4000) state.series.splice(0, state.series.length - 4000);
    state.last = f; state.frames += 1;
    try {
      drawTop(f); drawSide(f); bars(f); facts(f);
      const now = performance.now();
      if (now - state.plotted >= PLOT_EVERY_MS) { drawPlots(f); state.plotted = now; }
    } catch (e) {
      state.drawError = String(e);
    }
  }

  // -- the stream -----------------------------------------------------------------------------
  function connect() {
    const es = new EventSource("events");
    es.onopen = () => { $("conn").className = "on"; $("connText").textContent = "live"; };
    es.onerror = () => { $("conn").className = "off"; $("connText").textContent = "reconnecting"; };
    es.onmessage = (ev) => arrive(JSON.parse(ev.data));
  }

  // -- keys -----------------------------------------------------------------------------------
  // the dead-man: every key held is posted again every RENEW_MS; the run releases a key not
  // renewed for 0.35 s (hil.human.keys.PAGE_RENEW_S, PAGE_HOLD_S), so a page that closes,
  // freezes or loses its connection with a key down lets go of it
  const RENEW_MS = 100;
  function post(key, down, renew) {
    fetch("key", { method: "POST", headers: { "Content-Type": "application/json" },
                   body: JSON.stringify({ key, down }) })
      .then((r) => {
        if (!r.ok) state.postErrors += 1;
        else if (renew) state.renewed += 1;
        else state.posted += 1;
      })
      .catch(() => { state.postErrors += 1; });
  }
  setInterval(() => { held.forEach((k) => post(k, true, true)); }, RENEW_MS);
  function name(e) {
    const k = e.key.length === 1 ? e.key.toLowerCase() : e.key;
    return KEYS.has(k) && !e.ctrlKey && !e.metaKey && !e.altKey ? k : null;
  }
  function press(k) {
    if (held.has(k)) return;
    if (k !== " ") held.add(k);
    post(k, true);
    if (state.last) facts(state.last);
  }
  function release(k) {
    if (k === " ") { post(k, false); return; }
    if (!held.delete(k)) return;
    post(k, false);
    if (state.last) facts(state.last);
  }
  function releaseAll() { [...held].forEach(release); }
  window.addEventListener("keydown", (e) => {
    const k = name(e);
    if (k === null) return;
    e.preventDefault();
    if (!e.repeat) press(k);
  });
  window.addEventListener("keyup", (e) => {
    const k = name(e);
    if (k === null) return;
    e.preventDefault();
    release(k);
  });
  window.addEventListener("blur", releaseAll);
  document.addEventListener("visibilitychange", () => { if (document.hidden) releaseAll(); });
  document.querySelectorAll(".key").forEach((el) => {
    el.addEventListener("pointerdown", (e) => { e.preventDefault(); press(el.dataset.key); });
    el.addEventListener("pointerup", () => release(el.dataset.key));
    el.addEventListener("pointerleave", () => release(el.dataset.key));
  });

  weightLegend();
  connect();
})();
