/* cachecons trial viewer: the arena on a canvas, the PC curve beside it, playback controls.
 *
 * Served by `cachecons view RUN_DIR` it fetches api/trial and api/frames and polls them while
 * the trial runs; exported by `cachecons view RUN_DIR --export OUT.html` it reads the data
 * embedded in the page (#trial-data) and fetches nothing.  Frames arrive as gzip'd
 * little-endian arrays (see tools/viewer/export.py, frames_payload), unpacked with the browser's own
 * DecompressionStream.  window.cachecons exposes the shown state (for tests and the console).
 */
(function () {
  "use strict";

  const ROBOT_COLOURS = ["#1d3a8a", "#7b4a1e", "#11646b", "#8c1d40", "#3a3a3a", "#4e5d14", "#4a5fa8", "#7a6200"];
  const SPEEDS = [10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10000, 25000];
  const POLL_RUNNING_MS = 1500;
  const POLL_IDLE_MS = 5000;

  const $ = (id) => document.getElementById(id);
  const V = {
    mode: "served",
    ready: false,
    trial: null,
    n: 0,
    arrays: null,
    stateNames: [],
    generation: null,
    index: 0,
    playing: false,
    pos: 0,
    lastTime: 0,
    speed: 100,
    follow: true,
    zoom: 1,
    chartBox: null,
    drawn: { pucks: 0, robots: 0, cachePoints: 0 },
    robotHits: [],
    hover: -1,
    mouse: null,
    error: null,
  };

  // ------------------------------------------------------------------ data

  const TYPES = { f4: Float32Array, i4: Int32Array, i1: Int8Array, u2: Uint16Array };

  async function decodeArray(a) {
    const bin = atob(a.gzip_b64);
    const u8 = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) u8[i] = bin.charCodeAt(i);
    const stream = new Blob([u8]).stream().pipeThrough(new DecompressionStream("gzip"));
    const buf = await new Response(stream).arrayBuffer();
    return new TYPES[a.dtype](buf);
  }

  function concat(a, b) {
    const out = new a.constructor(a.length + b.length);
    out.set(a, 0);
    out.set(b, a.length);
    return out;
  }

  async function addFrames(payload) {
    const names = Object.keys(payload.arrays);
    const decoded = {};
    for (const k of names) decoded[k] = await decodeArray(payload.arrays[k]);
    const reset = payload.start === 0 || V.arrays === null || payload.generation !== V.generation;
    const wasAtEnd = V.n === 0 || V.index >= V.n - 1;
    if (reset) {
      V.arrays = decoded;
      V.n = payload.count;
    } else {
      for (const k of names) V.arrays[k] = concat(V.arrays[k], decoded[k]);
      V.n += payload.count;
    }
    V.generation = payload.generation;
    V.stateNames = payload.state_names;
    if (reset && !V.playing) V.index = V.trial && V.trial.status === "running" ? Math.max(0, V.n - 1) : 0;
    else if (V.follow && wasAtEnd && !V.playing) V.index = Math.max(0, V.n - 1);
    V.index = Math.min(V.index, Math.max(0, V.n - 1));
  }

  function stepAt(i) {
    return V.n ? V.arrays.steps[i] : 0;
  }

  // the last index whose step is <= s
  function indexAtStep(s) {
    const st = V.arrays ? V.arrays.steps : null;
    if (!st || V.n === 0) return 0;
    let lo = 0, hi = V.n - 1;
    if (s <= st[0]) return 0;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (st[mid] <= s) lo = mid; else hi = mid - 1;
    }
    return lo;
  }

  function metricAt(s) {
    const m = V.trial.metrics;
    let lo = -1, hi = m.step.length - 1;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (m.step[mid] <= s) lo = mid; else hi = mid - 1;
    }
    return lo;
  }

  // ------------------------------------------------------------------ formatting

  const fmtInt = (v) => (v === null || v === undefined ? "–" : Number(v).toLocaleString("en-US"));
  const fmtStep = (v) => (v >= 10000 && v % 1000 === 0 ? v / 1000 + "k" : fmtInt(v));
  const rgbCss = (c, a) => `rgba(${Math.round(c[0] * 255)},${Math.round(c[1] * 255)},${Math.round(c[2] * 255)},${a === undefined ? 1 : a})`;
  const robotColour = (r) => ROBOT_COLOURS[r % ROBOT_COLOURS.length];

  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "class") e.className = v; else e.setAttribute(k, v);
    }
    for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    return e;
  }

  function swatch(rgb) {
    const s = el("span", { class: "swatch" });
    s.style.background = rgbCss(rgb);
    return s;
  }

  // ------------------------------------------------------------------ canvas helpers

  function fit(canvas) {
    const dpr = window.devicePixelRatio || 1;
    const r = canvas.getBoundingClientRect();
    const w = Math.max(1, Math.round(r.width * dpr)), h = Math.max(1, Math.round(r.height * dpr));
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
    }
    return { w: r.width, h: r.height, dpr };
  }

  function remPx() {
    return parseFloat(getComputedStyle(document.documentElement).fontSize) || 16;
  }

  function roundedSquare(ctx, hw, cr) {
    ctx.beginPath();
    ctx.moveTo(-hw + cr, -hw);
    ctx.lineTo(hw - cr, -hw);
    ctx.arc(hw - cr, -hw + cr, cr, -Math.PI / 2, 0);
    ctx.lineTo(hw, hw - cr);
    ctx.arc(hw - cr, hw - cr, cr, 0, Math.PI / 2);
    ctx.lineTo(-hw + cr, hw);
    ctx.arc(-hw + cr, hw - cr, cr, Math.PI / 2, Math.PI);
    ctx.lineTo(-hw, -hw + cr);
    ctx.arc(-hw + cr, -hw + cr, cr, Math.PI, 1.5 * Math.PI);
    ctx.closePath();
  }

  function polygon(ctx, pts) {
    ctx.beginPath();
    pts.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
    ctx.closePath();
  }

  // a robot in its own frame (metres), the context already in that frame; px = metres per pixel
  function drawRobotBody(ctx, shape, colour, px) {
    ctx.lineJoin = "round";
    if (shape) {
      const parts = [shape.hull, ...shape.shoulders];
      for (const part of parts) {
        polygon(ctx, part);
        ctx.fillStyle = "rgba(255,255,255,0.9)";
        ctx.fill();
        ctx.fillStyle = colour + "55";
        ctx.fill();
        ctx.strokeStyle = colour;
        ctx.lineWidth = 2 * px;
        ctx.stroke();
      }
      const g = shape.gripper_centre, a = shape.gripper_open_half_angle_rad;
      const rr = (shape.gripper_inner_radius + shape.gripper_outer_radius) / 2;
      ctx.beginPath();
      ctx.arc(g[0], g[1], rr, a, 2 * Math.PI - a);
      ctx.strokeStyle = "#6b6b6b";
      ctx.lineWidth = Math.max(shape.gripper_outer_radius - shape.gripper_inner_radius, 2 * px);
      ctx.stroke();
      // heading: an arrow along the hull's axis
      const back = Math.min(...shape.hull.map((p) => p[0]));
      const front = Math.max(...shape.hull.map((p) => p[0]));
      const len = front - back;
      ctx.beginPath();
      ctx.moveTo(front - 0.02 * len, 0);
      ctx.lineTo(front - 0.3 * len, 0.16 * len);
      ctx.lineTo(front - 0.3 * len, -0.16 * len);
      ctx.closePath();
      ctx.fillStyle = colour;
      ctx.fill();
    } else {
      ctx.beginPath();
      ctx.arc(-0.045, 0, 0.07, 0, 2 * Math.PI);
      ctx.fillStyle = "rgba(255,255,255,0.9)";
      ctx.fill();
      ctx.fillStyle = colour + "55";
      ctx.fill();
      ctx.strokeStyle = colour;
      ctx.lineWidth = 2 * px;
      ctx.stroke();
      ctx.beginPath();
      ctx.moveTo(-0.045, 0);
      ctx.lineTo(0.06, 0);
      ctx.lineWidth = 3 * px;
      ctx.stroke();
    }
  }

  function gripperCentre(shape) {
    return shape ? shape.gripper_centre : [0.06, 0];
  }

  function bodyCentre(shape) {
    if (!shape) return [-0.045, 0];
    const xs = shape.hull.map((p) => p[0]);
    return [(Math.min(...xs) + Math.max(...xs)) / 2, 0];
  }

  // ------------------------------------------------------------------ the arena

  function drawArena() {
    const canvas = $("arena");
    const { w, h, dpr } = fit(canvas);
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const drawn = { pucks: 0, robots: 0, cachePoints: 0 };
    V.robotHits = [];
    const sc = V.trial && V.trial.scene;
    if (!sc) {
      V.drawn = drawn;
      return;
    }
    const rem = remPx();
    const hw = sc.half_width_m, cr = sc.corner_radius_m;
    const margin = Math.max(1.6 * rem, 0.035 * Math.min(w, h));
    const s = (Math.min(w, h) - 2 * margin) / (2 * hw); // pixels per metre
    const cx = w / 2, cy = h / 2;
    const px = 1 / s;
    const world = () => ctx.setTransform(dpr * s, 0, 0, -dpr * s, dpr * cx, dpr * cy);
    const toPx = (x, y) => [cx + x * s, cy - y * s];

    // floor and wall
    world();
    roundedSquare(ctx, hw, cr);
    ctx.fillStyle = "#fbfbf8";
    ctx.fill();
    ctx.lineWidth = Math.max(4 * px, 0.012);
    ctx.strokeStyle = "#15181c";
    ctx.stroke();

    // scale bar (0.5 m, or 1 m in a big arena), below the arena's bottom-left corner
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const bar = hw > 2 ? 1 : 0.5;
    const [bx, by] = toPx(-hw, -hw);
    const y0 = Math.min(h - 0.45 * margin, by + 0.55 * margin);
    ctx.strokeStyle = "#444";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(bx, y0 - 4);
    ctx.lineTo(bx, y0);
    ctx.lineTo(bx + bar * s, y0);
    ctx.lineTo(bx + bar * s, y0 - 4);
    ctx.stroke();
    ctx.fillStyle = "#444";
    ctx.font = `${Math.round(0.8 * rem)}px system-ui, sans-serif`;
    ctx.textBaseline = "middle";
    ctx.fillText(`${bar * 100} cm`, bx + bar * s + 6, y0 - 1);
    ctx.textAlign = "right";
    ctx.fillText(`arena ${(2 * hw).toFixed(2)} m`, toPx(hw, 0)[0], y0 - 1);
    ctx.textAlign = "left";

    if (V.n === 0) {
      V.drawn = drawn;
      return;
    }
    const i = V.index;
    const A = V.arrays;
    const N = sc.n_pucks, R = sc.n_robots, C = sc.colours.length;
    const rgb = sc.colour_rgb;
    world();
    // pucks
    const pr = sc.puck_radius_m;
    for (let j = 0; j < N; j++) {
      const x = A.puck_xy_m[(i * N + j) * 2], y = A.puck_xy_m[(i * N + j) * 2 + 1];
      if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
      ctx.beginPath();
      ctx.arc(x, y, pr, 0, 2 * Math.PI);
      ctx.fillStyle = rgbCss(rgb[sc.puck_colour[j]] || [0.5, 0.5, 0.5]);
      ctx.fill();
      ctx.lineWidth = Math.max(1 * px, 0.002);
      ctx.strokeStyle = "rgba(0,0,0,0.55)";
      ctx.stroke();
      drawn.pucks++;
    }
    // robots
    const shape = sc.robot_shape_m;
    const gc = gripperCentre(shape), bc = bodyCentre(shape);
    for (let r = 0; r < R; r++) {
      const o = (i * R + r) * 3;
      const x = A.robot_poses[o], y = A.robot_poses[o + 1], th = A.robot_poses[o + 2];
      if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
      world();
      ctx.translate(x, y);
      ctx.rotate(th);
      drawRobotBody(ctx, shape, robotColour(r), px);
      const carried = A.carried[i * R + r];
      if (carried !== -1) {
        ctx.beginPath();
        const ringR = shape ? shape.gripper_inner_radius : 0.036;
        ctx.arc(gc[0], gc[1], ringR, 0, 2 * Math.PI);
        ctx.lineWidth = Math.max(4 * px, 0.008);
        if (carried >= 0) {
          ctx.strokeStyle = rgbCss(rgb[carried]);
          ctx.setLineDash([]);
        } else {
          ctx.strokeStyle = "#111";
          ctx.setLineDash([4 * px, 3 * px]);
        }
        ctx.stroke();
        ctx.setLineDash([]);
        ctx.beginPath();
        ctx.arc(gc[0], gc[1], ringR + Math.max(2 * px, 0.004), 0, 2 * Math.PI);
        ctx.lineWidth = 1 * px;
        ctx.strokeStyle = "#111";
        ctx.stroke();
      }
      // index label, upright
      const c = Math.cos(th), sn = Math.sin(th);
      const lx = x + c * bc[0] - sn * bc[1], ly = y + sn * bc[0] + c * bc[1];
      const [lpx, lpy] = toPx(lx, ly);
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      ctx.font = `700 ${Math.max(10, Math.round(0.042 * s))}px system-ui, sans-serif`;
      ctx.textAlign = "center";
      ctx.textBaseline = "middle";
      ctx.fillStyle = robotColour(r);
      ctx.fillText(String(r), lpx, lpy);
      ctx.textAlign = "left";
      V.robotHits.push({ r, x: lpx, y: lpy, radius: Math.max(14, 0.085 * s) });
      drawn.robots++;
    }
    // cache points: squares in the colour they belong to, edged in the robot's colour
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const side = Math.max(10, 0.045 * s);
    for (let r = 0; r < R; r++) {
      for (let k = 0; k < C; k++) {
        const o = ((i * R + r) * C + k) * 2;
        const x = A.cache_points_m[o], y = A.cache_points_m[o + 1];
        if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
        const [qx, qy] = toPx(x, y);
        ctx.fillStyle = rgbCss(rgb[k]);
        ctx.fillRect(qx - side / 2, qy - side / 2, side, side);
        ctx.lineWidth = Math.max(2, side / 6);
        ctx.strokeStyle = robotColour(r);
        ctx.strokeRect(qx - side / 2, qy - side / 2, side, side);
        drawn.cachePoints++;
      }
    }
    // the hovered robot
    if (V.hover >= 0) {
      const hit = V.robotHits.find((q) => q.r === V.hover);
      if (hit) {
        ctx.beginPath();
        ctx.arc(hit.x, hit.y, hit.radius * 1.25, 0, 2 * Math.PI);
        ctx.lineWidth = 2;
        ctx.strokeStyle = "#f2a541";
        ctx.stroke();
      }
    }
    V.drawn = drawn;
  }

  // ------------------------------------------------------------------ the PC chart

  function niceStep(range, target) {
    const raw = range / Math.max(1, target);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const m of [1, 2, 2.5, 5, 10]) if (m * p >= raw) return m * p;
    return 10 * p;
  }

  function chartMaxStep() {
    const t = V.trial;
    let m = t.config.steps || 0;
    if (t.metrics.step.length) m = Math.max(m, t.metrics.step[t.metrics.step.length - 1]);
    if (V.n) m = Math.max(m, stepAt(V.n - 1));
    return Math.max(m, 1);
  }

  // the steps the chart spans: the whole trial, or 1/zoom of it around the shown step
  function chartRange() {
    const total = chartMaxStep();
    const zoom = V.zoom || 1;
    if (zoom <= 1) return [0, total];
    const every = V.trial.config.every || 1;
    const width = Math.min(total, Math.max(total / zoom, 4 * every)); // at least 4 records
    const centre = V.n ? stepAt(V.index) : 0;
    const x0 = Math.max(0, Math.min(total - width, centre - width / 2));
    return [x0, x0 + width];
  }

  function drawChart() {
    const canvas = $("pc-chart");
    const { w, h, dpr } = fit(canvas);
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    if (!V.trial) return;
    const rem = remPx();
    const fs = Math.round(0.78 * rem);
    ctx.font = `${fs}px system-ui, sans-serif`;
    const L = 2.2 * fs + 18, Rm = 1.6 * fs, T = 8, B = 2.4 * fs + 6;
    const pw = w - L - Rm, ph = h - T - B;
    const [x0, x1] = chartRange();
    const X = (s) => L + ((s - x0) / (x1 - x0)) * pw;
    const Y = (v) => T + (1 - v / 100) * ph;
    V.chartBox = { L, pw, x0, x1 };
    // grid and y axis
    ctx.strokeStyle = "#e3e7ec";
    ctx.lineWidth = 1;
    ctx.fillStyle = "#4a525c";
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (let v = 0; v <= 100; v += 25) {
      ctx.beginPath();
      ctx.moveTo(L, Y(v));
      ctx.lineTo(L + pw, Y(v));
      ctx.stroke();
      ctx.fillText(String(v), L - 5, Y(v));
    }
    // x axis
    const dx = niceStep(x1 - x0, Math.max(2, Math.floor(pw / (4.5 * fs))));
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    for (let s = Math.ceil(x0 / dx) * dx; s <= x1 + 1e-9; s += dx) {
      ctx.beginPath();
      ctx.moveTo(X(s), T);
      ctx.lineTo(X(s), T + ph);
      ctx.stroke();
      ctx.fillText(fmtStep(Math.round(s)), X(s), T + ph + 4);
    }
    ctx.strokeStyle = "#7b8590";
    ctx.strokeRect(L, T, pw, ph);
    // axis titles
    ctx.fillStyle = "#1b1f24";
    ctx.textBaseline = "bottom";
    ctx.fillText("step", L + pw / 2, h - 1);
    ctx.save();
    ctx.translate(fs * 0.2, T + ph / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textBaseline = "top";
    ctx.fillText("PC (%)", 0, 0);
    ctx.restore();
    // 50 % and STC, the curve and the cursor, inside the plot
    const summ = V.trial.summary;
    ctx.save();
    ctx.beginPath();
    ctx.rect(L, T - 5, pw, ph + 10);
    ctx.clip();
    ctx.setLineDash([5, 4]);
    ctx.strokeStyle = "#9aa3ad";
    ctx.beginPath();
    ctx.moveTo(L, Y(50));
    ctx.lineTo(L + pw, Y(50));
    ctx.stroke();
    if (summ && summ.stc !== null && summ.stc >= 0) {
      ctx.strokeStyle = "#2f9e44";
      ctx.beginPath();
      ctx.moveTo(X(summ.stc), T);
      ctx.lineTo(X(summ.stc), T + ph);
      ctx.stroke();
    }
    ctx.setLineDash([]);
    const m = V.trial.metrics;
    ctx.beginPath();
    m.step.forEach((s, k) => (k ? ctx.lineTo(X(s), Y(m.pc[k])) : ctx.moveTo(X(s), Y(m.pc[k]))));
    ctx.strokeStyle = "#1f4fd1";
    ctx.lineWidth = 2;
    ctx.stroke();
    // the cursor at the shown step
    if (V.n) {
      const s = stepAt(V.index);
      ctx.strokeStyle = "#d9480f";
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(X(s), T);
      ctx.lineTo(X(s), T + ph);
      ctx.stroke();
      const k = metricAt(s);
      if (k >= 0) {
        ctx.beginPath();
        ctx.arc(X(m.step[k]), Y(m.pc[k]), 4.5, 0, 2 * Math.PI);
        ctx.fillStyle = "#d9480f";
        ctx.fill();
      }
    }
    ctx.restore();
    // legend, bottom right inside the plot
    const items = [["PC", "#1f4fd1", []], ["shown step", "#d9480f", []]];
    if (summ && summ.stc !== null && summ.stc >= 0) items.push(["STC", "#2f9e44", [5, 4]]);
    ctx.font = `${Math.round(0.72 * rem)}px system-ui, sans-serif`;
    ctx.textAlign = "left";
    ctx.textBaseline = "middle";
    let lx = L + pw - 6;
    const ly = T + ph - 0.9 * fs;
    for (const [label, colour, dash] of items.reverse()) {
      const tw = ctx.measureText(label).width;
      lx -= tw + 24;
      ctx.fillStyle = "rgba(255,255,255,0.85)";
      ctx.fillRect(lx - 2, ly - 0.7 * fs, tw + 24, 1.4 * fs);
      ctx.strokeStyle = colour;
      ctx.setLineDash(dash);
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(lx, ly);
      ctx.lineTo(lx + 16, ly);
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = "#1b1f24";
      ctx.fillText(label, lx + 20, ly);
      lx -= 6;
    }
  }

  // ------------------------------------------------------------------ panels

  function row(table, label, ...value) {
    table.append(el("tr", {}, el("th", { scope: "row" }, label), el("td", {}, ...value)));
  }

  function renderInfo() {
    const t = V.trial;
    const c = t.config, s = t.summary, f = t.frames;
    document.title = `${c.behaviour} · ${t.name} · cachecons view`;
    $("title").textContent = t.name;
    $("subtitle").textContent = `${c.behaviour}, ${c.colours.length} colour${c.colours.length === 1 ? "" : "s"}, ${c.pucks} pucks, ${c.robots} robots, seed ${c.seed}`;
    const badge = $("status");
    let status = t.status;
    if (t.exported && status === "running") status = "running when exported";
    badge.textContent = status;
    badge.className = "badge " + (t.status === "finished" ? "finished" : t.status === "running" ? "running" : t.status === "interrupted" || t.status === "failed" ? "interrupted" : "");
    const upd = $("updated");
    if (t.status === "running" && !t.exported) {
      const stale = t.updated_s_ago > Math.max(30, 4 * c.flush_every_s);
      upd.textContent = stale
        ? `no update for ${Math.round(t.updated_s_ago)} s: stopped without finishing?`
        : `following the files (updated ${Math.round(t.updated_s_ago)} s ago)`;
    } else upd.textContent = t.exported ? "exported page" : "";
    $("notes").textContent = t.notes.join(" · ");

    const stats = $("stats");
    stats.replaceChildren();
    row(stats, "Status", s && s.reason ? `${status}: ${s.reason}` : status);
    if (s) {
      row(stats, "Steps done", `${fmtInt(s.steps_done)} of ${fmtInt(s.steps_planned)}`);
      const sofar = t.status === "running" || t.status === "interrupted" || t.status === "failed";
      row(stats, sofar ? "Latest PC" : "Final PC", s.final_pc === null ? "–" : `${s.final_pc.toFixed(2)} %`);
      row(stats, "STC", s.stc === null ? "–" : s.stc < 0 ? "not reached (PC never 50 %)" : `${fmtInt(s.stc)} steps`);
      row(stats, sofar ? "TWC so far" : "TWC", s.twc === null ? "–" : s.twc.toFixed(3));
      const faults = s.faults ? Object.entries(s.faults) : [];
      if (faults.length) row(stats, "Faults", faults.map(([k, v]) => `${k} ${v}`).join(", "));
      if (s.steps_per_s) row(stats, "Speed", `${fmtInt(Math.round(s.steps_per_s))} steps/s`);
    } else row(stats, "Summary", "not written yet");
    const src = f.source === "trace" ? `trace, every ${f.every} steps` : `robots.csv and pucks.csv, every ${f.every} steps`;
    row(stats, "Records", `${fmtInt(f.count)} (${src})`);

    const cfg = $("config");
    cfg.replaceChildren();
    const params = Object.keys(c.params || {}).length ? el("div", { class: "params" }, JSON.stringify(c.params).replace(/[{}"]/g, "").replace(/,/g, ", ").replace(/:/g, ": ")) : "";
    row(cfg, "Behaviour", el("b", {}, c.behaviour), params);
    const cols = el("span");
    (t.scene ? t.scene.colour_rgb : []).forEach((rgb, k) => cols.append(swatch(rgb), c.colours[k] + (k < c.colours.length - 1 ? ", " : "")));
    row(cfg, "Colours", cols);
    row(cfg, "Pucks", fmtInt(c.pucks));
    row(cfg, "Robots", fmtInt(c.robots));
    row(cfg, "Seed", String(c.seed));
    row(cfg, "Steps", fmtInt(c.steps));
    row(cfg, "Arena", `${(1.87 * c.arena_scale).toFixed(2)} m (scale ${c.arena_scale})`);
    row(cfg, "Camera", c.camera);
    if (c.shift_every || c.shuffle_every) {
      row(cfg, "Disturbances", [c.shift_every ? `shift every ${c.shift_every}` : "", c.shuffle_every ? `shuffle every ${c.shuffle_every}` : ""].filter(Boolean).join(", "));
    }
    if (c.description) row(cfg, "Description", c.description);

    renderLegend();
    const files = $("files");
    files.replaceChildren();
    if (!t.exported && t.files.length) {
      for (const name of t.files) files.append(el("li", {}, el("a", { href: "files/" + name.split("/").map(encodeURIComponent).join("/") }, name)));
      $("files-card").hidden = false;
    }
    updateControls();
  }

  function legendIcon(draw) {
    const size = 26;
    const cv = el("canvas", { width: String(size * 2), height: String(size * 2), "aria-hidden": "true" });
    cv.style.width = cv.style.height = size + "px";
    const ctx = cv.getContext("2d");
    ctx.scale(2, 2);
    draw(ctx, size);
    return cv;
  }

  function renderLegend() {
    const t = V.trial, sc = t.scene;
    const box = $("legend");
    box.replaceChildren();
    if (!sc) return;
    const item = (...xs) => box.append(el("div", { class: "item" }, ...xs));
    sc.colours.forEach((name, k) => {
      item(
        legendIcon((ctx, z) => {
          ctx.beginPath();
          ctx.arc(z / 2, z / 2, z * 0.3, 0, 2 * Math.PI);
          ctx.fillStyle = rgbCss(sc.colour_rgb[k]);
          ctx.fill();
          ctx.strokeStyle = "rgba(0,0,0,0.55)";
          ctx.stroke();
        }),
        el("span", {}, `${name} puck`),
      );
    });
    const R = Math.min(sc.n_robots, ROBOT_COLOURS.length);
    const robots = el("span");
    for (let r = 0; r < R; r++) {
      const tag = el("b", {}, `${r}`);
      tag.style.color = robotColour(r);
      robots.append(tag, r < R - 1 ? " " : "");
    }
    if (sc.n_robots > R) robots.append(" … (colours repeat)");
    item(
      legendIcon((ctx, z) => {
        ctx.translate(z / 2 + 2, z / 2);
        const k = z / 0.2;
        ctx.scale(k, -k);
        drawRobotBody(ctx, sc.robot_shape_m, ROBOT_COLOURS[0], 1 / k);
      }),
      el("span", {}, "robot ", robots, " (arrow: heading)"),
    );
    item(
      legendIcon((ctx, z) => {
        ctx.fillStyle = rgbCss(sc.colour_rgb[0]);
        ctx.fillRect(z * 0.25, z * 0.25, z * 0.5, z * 0.5);
        ctx.lineWidth = 2.5;
        ctx.strokeStyle = ROBOT_COLOURS[0];
        ctx.strokeRect(z * 0.25, z * 0.25, z * 0.5, z * 0.5);
      }),
      el("span", {}, "cache point (fill: colour, edge: robot)"),
    );
    item(
      legendIcon((ctx, z) => {
        ctx.beginPath();
        ctx.arc(z / 2, z / 2, z * 0.26, 0, 2 * Math.PI);
        ctx.fillStyle = rgbCss(sc.colour_rgb[0]);
        ctx.fill();
        ctx.beginPath();
        ctx.arc(z / 2, z / 2, z * 0.38, 0, 2 * Math.PI);
        ctx.lineWidth = 3;
        ctx.strokeStyle = rgbCss(sc.colour_rgb[0]);
        ctx.stroke();
      }),
      el("span", {}, "carried puck (ring in its colour; dashed: colour unknown)"),
    );
  }

  function updateControls() {
    const slider = $("slider");
    slider.max = String(Math.max(0, V.n - 1));
    slider.value = String(V.index);
    slider.disabled = V.n === 0;
    const s = stepAt(V.index);
    $("step-now").textContent = V.n ? fmtInt(s) : "–";
    $("step-max").textContent = fmtInt(Math.max(V.trial ? V.trial.config.steps : 0, V.n ? stepAt(V.n - 1) : 0));
    $("play-label").textContent = V.playing ? "Pause" : "Play";
    $("icon-play").classList.toggle("off", V.playing);
    $("icon-pause").classList.toggle("off", !V.playing);
    const k = V.trial && V.n ? metricAt(s) : -1;
    if (k >= 0) {
      $("pc-step").textContent = fmtInt(V.trial.metrics.step[k]);
      $("pc-now").textContent = `${V.trial.metrics.pc[k].toFixed(2)} %`;
    } else {
      $("pc-step").textContent = V.n ? fmtInt(s) : "–";
      $("pc-now").textContent = "–";
    }
    const note = $("frame-note");
    const f = V.trial ? V.trial.frames : null;
    let text = "";
    if (f && f.stop) text = `${f.stop}: showing the records before it`;
    else if (V.trial && V.n === 0) text = V.trial.status === "running" || V.trial.status === "starting" ? "waiting for the first records…" : "no records to show";
    note.textContent = text;
    note.hidden = !text;
  }

  function render() {
    drawArena();
    drawChart();
    updateControls();
    updateTooltip();
  }

  // ------------------------------------------------------------------ hover

  function updateTooltip() {
    const tip = $("tooltip");
    if (!V.mouse || !V.n) {
      V.hover = -1;
      tip.hidden = true;
      return;
    }
    let best = -1, bestD = Infinity;
    for (const q of V.robotHits) {
      const d = Math.hypot(q.x - V.mouse.x, q.y - V.mouse.y);
      if (d < q.radius && d < bestD) { best = q.r; bestD = d; }
    }
    const changed = best !== V.hover;
    V.hover = best;
    if (best < 0) {
      tip.hidden = true;
      if (changed) drawArena();
      return;
    }
    const sc = V.trial.scene, A = V.arrays, R = sc.n_robots, C = sc.colours.length, i = V.index;
    const state = V.stateNames[A.state[i * R + best]] || "?";
    const carried = A.carried[i * R + best];
    const carries = carried === -1 ? "nothing" : carried >= 0 ? `a ${sc.colours[carried]} puck` : "a puck (colour not recorded)";
    const caches = [];
    for (let k = 0; k < C; k++) {
      const o = ((i * R + best) * C + k) * 2;
      const x = A.cache_points_m[o], y = A.cache_points_m[o + 1], n = A.cache_sizes[(i * R + best) * C + k];
      if (Number.isFinite(x)) caches.push(`${sc.colours[k]} (${x.toFixed(2)}, ${y.toFixed(2)}) m${Number.isFinite(n) ? `, size ${n}` : ""}`);
    }
    tip.replaceChildren(
      el("div", {}, el("b", {}, `Robot ${best}`)),
      el("div", {}, "state: ", el("b", {}, state)),
      el("div", {}, "carrying: ", el("b", {}, carries)),
      el("div", {}, "cache points: ", caches.length ? caches.join("; ") : "none"),
    );
    tip.hidden = false;
    const panel = $("arena-panel").getBoundingClientRect();
    const tw = tip.offsetWidth, th = tip.offsetHeight;
    let x = V.mouse.x + 16, y = V.mouse.y + 16;
    if (x + tw > panel.width - 4) x = V.mouse.x - tw - 16;
    if (y + th > panel.height - 4) y = V.mouse.y - th - 16;
    tip.style.left = Math.max(4, x) + "px";
    tip.style.top = Math.max(4, y) + "px";
    if (changed) drawArena();
  }

  // ------------------------------------------------------------------ playback

  function seekIndex(i) {
    V.index = Math.max(0, Math.min(V.n - 1, i | 0));
    V.pos = stepAt(V.index);
    V.follow = V.index >= V.n - 1;
    render();
  }

  function setPlaying(on) {
    if (on && V.n > 1 && V.index >= V.n - 1 && !(V.trial.status === "running" && !V.trial.exported)) seekIndex(0);
    V.playing = on && V.n > 0;
    V.pos = stepAt(V.index);
    V.lastTime = performance.now();
    updateControls();
    if (V.playing) requestAnimationFrame(tick);
  }

  function tick(now) {
    if (!V.playing) return;
    const dt = Math.min(0.25, (now - V.lastTime) / 1000);
    V.lastTime = now;
    V.pos += V.speed * dt;
    const last = stepAt(V.n - 1);
    if (V.pos >= last) {
      V.pos = last;
      V.index = V.n - 1;
      const live = V.trial.status === "running" && !V.trial.exported;
      if (!live) V.playing = false; // a live trial waits at its newest record
    } else V.index = indexAtStep(V.pos);
    V.follow = V.index >= V.n - 1;
    render();
    if (V.playing) requestAnimationFrame(tick);
  }

  function setSpeed(v) {
    V.speed = v;
    $("speed").value = String(v);
  }

  function defaultSpeed() {
    const last = Math.max(V.trial.config.steps || 0, V.n ? stepAt(V.n - 1) : 0);
    const want = last / 60; // the whole trial in about a minute
    return SPEEDS.find((v) => v >= want) || SPEEDS[SPEEDS.length - 1];
  }

  function bindControls() {
    const zoom = $("zoom");
    zoom.addEventListener("change", () => {
      V.zoom = Number(zoom.value);
      drawChart();
    });
    $("pc-chart").addEventListener("click", (e) => {
      const b = V.chartBox, r = $("pc-chart").getBoundingClientRect();
      if (!b || !V.n) return;
      const f = (e.clientX - r.left - b.L) / b.pw;
      if (f >= 0 && f <= 1) seekIndex(indexAtStep(b.x0 + f * (b.x1 - b.x0)));
    });
    const sel = $("speed");
    for (const v of SPEEDS) sel.append(el("option", { value: String(v) }, `${fmtInt(v)} steps/s`));
    sel.addEventListener("change", () => setSpeed(Number(sel.value)));
    $("play").addEventListener("click", () => setPlaying(!V.playing));
    $("first").addEventListener("click", () => seekIndex(0));
    $("last").addEventListener("click", () => seekIndex(V.n - 1));
    $("prev").addEventListener("click", () => seekIndex(V.index - 1));
    $("next").addEventListener("click", () => seekIndex(V.index + 1));
    $("slider").addEventListener("input", (e) => seekIndex(Number(e.target.value)));
    document.addEventListener("keydown", (e) => {
      if (e.target && (e.target.tagName === "SELECT" || e.target.tagName === "BUTTON") && (e.key === " " || e.key === "Enter")) return;
      if (e.target && e.target.tagName === "SELECT") return;
      const jump = Math.max(1, Math.round(V.n / 20));
      let handled = true;
      switch (e.key) {
        case " ": setPlaying(!V.playing); break;
        case "ArrowRight": seekIndex(V.index + (e.shiftKey ? jump : 1)); break;
        case "ArrowLeft": seekIndex(V.index - (e.shiftKey ? jump : 1)); break;
        case "PageDown": seekIndex(V.index + jump); break;
        case "PageUp": seekIndex(V.index - jump); break;
        case "Home": seekIndex(0); break;
        case "z": case "Z": {
          const opts = [1, 10, 100];
          V.zoom = opts[(opts.indexOf(V.zoom || 1) + 1) % opts.length];
          $("zoom").value = String(V.zoom);
          drawChart();
          break;
        }
        case "End": seekIndex(V.n - 1); break;
        case "+": case "=": case "]": setSpeed(SPEEDS[Math.min(SPEEDS.length - 1, SPEEDS.indexOf(V.speed) + 1)]); break;
        case "-": case "_": case "[": setSpeed(SPEEDS[Math.max(0, SPEEDS.indexOf(V.speed) - 1)]); break;
        default: handled = false;
      }
      if (handled) e.preventDefault();
    });
    const canvas = $("arena");
    canvas.addEventListener("mousemove", (e) => {
      const r = canvas.getBoundingClientRect();
      V.mouse = { x: e.clientX - r.left, y: e.clientY - r.top };
      updateTooltip();
    });
    canvas.addEventListener("mouseleave", () => {
      V.mouse = null;
      updateTooltip();
      drawArena();
    });
    window.addEventListener("resize", () => render());
  }

  // ------------------------------------------------------------------ loading and polling

  function showError(msg) {
    V.error = msg;
    const b = $("status");
    b.textContent = msg;
    b.className = "badge error";
  }

  async function getJSON(url) {
    const r = await fetch(url, { cache: "no-store" });
    if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
    return r.json();
  }

  async function poll() {
    let delay = POLL_IDLE_MS;
    try {
      const info = await getJSON("api/trial");
      const genChanged = info.frames.generation !== V.generation;
      V.trial = info;
      V.error = null;
      if (genChanged || info.frames.count < V.n) await addFrames(await getJSON("api/frames?start=0"));
      else if (info.frames.count > V.n) await addFrames(await getJSON(`api/frames?start=${V.n}`));
      renderInfo();
      render();
      if (info.status === "running" || info.status === "starting") delay = POLL_RUNNING_MS;
    } catch (err) {
      showError(`server unreachable (${err.message}); retrying`);
    }
    setTimeout(poll, delay);
  }

  async function boot() {
    bindControls();
    const embedded = $("trial-data");
    try {
      if (embedded) {
        V.mode = "export";
        const data = JSON.parse(embedded.textContent);
        V.trial = data.trial;
        await addFrames(data.frames);
        V.index = 0;
      } else {
        V.trial = await getJSON("api/trial");
        await addFrames(await getJSON("api/frames?start=0"));
        V.index = V.trial.status === "running" ? Math.max(0, V.n - 1) : 0;
      }
    } catch (err) {
      showError(`cannot load the trial: ${err.message}`);
      return;
    }
    setSpeed(defaultSpeed());
    renderInfo();
    render();
    V.ready = true;
    if (V.mode === "served") setTimeout(poll, V.trial.status === "running" ? POLL_RUNNING_MS : POLL_IDLE_MS);
  }

  window.cachecons = {
    state() {
      const k = V.trial && V.n ? metricAt(stepAt(V.index)) : -1;
      return {
        ready: V.ready,
        mode: V.mode,
        error: V.error,
        status: V.trial ? V.trial.status : null,
        source: V.trial ? V.trial.frames.source : null,
        stop: V.trial ? V.trial.frames.stop : null,
        index: V.index,
        step: V.n ? stepAt(V.index) : null,
        nFrames: V.n,
        firstStep: V.n ? stepAt(0) : null,
        lastStep: V.n ? stepAt(V.n - 1) : null,
        playing: V.playing,
        speed: V.speed,
        nPucks: V.trial && V.trial.scene ? V.trial.scene.n_pucks : null,
        nRobots: V.trial && V.trial.scene ? V.trial.scene.n_robots : null,
        drawnPucks: V.drawn.pucks,
        drawnRobots: V.drawn.robots,
        drawnCachePoints: V.drawn.cachePoints,
        pcStep: k >= 0 ? V.trial.metrics.step[k] : null,
        pcText: $("pc-now").textContent,
        hover: V.hover,
        chart: V.chartBox,
      };
    },
    // where each robot's number is drawn, in CSS pixels from the arena canvas's top left
    robots() { return V.robotHits.map((q) => ({ robot: q.r, x: q.x, y: q.y })); },
    seekStep(s) { seekIndex(indexAtStep(s)); },
    seekIndex,
    play() { setPlaying(true); },
    pause() { setPlaying(false); },
  };

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", boot);
  else boot();
})();
