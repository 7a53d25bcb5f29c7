// The replay of a recorded run (templates/replay_body.html): the drive view's scene (scene.js,
// imported, not copied) drawn from the stored steps; play and pause at 0.25–4×; a timeline to
// scrub; plotly plots on one time axis with a cursor at the tick shown; a top-down map of the
// path coloured by intervention. Steps come in windows of WINDOW ticks: a few seconds (FIRST)
// first, drawn at once, then every window in the background; a scrub to a place not loaded yet
// asks for the few seconds around it (NEAR each side), draws them, then its window. They come
// from /api/v1/sessions/{id}/steps, or from the data a self-contained file carries
// (#replay-data). A second run (?with=RUN_ID) is overlaid: the orange car, dashed lines.
// window.hcsfReplay is read by the tests and the benchmark. See docs/web.md.
import { Scene } from "../drive/scene.js";

const WINDOW = 900;            // steps per window (30 s at 30 Hz; hcsf/web/replay.py's WINDOW)
const FIRST = 90;              // the steps asked for with the page (hcsf/web/replay.py's FIRST)
const NEAR = 45;               // a scrub to a place not loaded: this many ticks each side first
const JUMP_M = 20;             // a longer move between two ticks is a reset: never interpolated
const POLL_RUNNING_MS = 3000;  // a run still running: look for new steps this often
const MAP_EVERY = 3;           // the map draws every third tick
const PLOT_POINTS = 800;       // a chart's line: at most this many buckets (its lowest and highest)
const EVENTS = {
  lap: ["Lap", "#1a7f37"], out_of_track: ["Off track", "#b42318"], collision: ["Collision", "#d4380d"],
  reset: ["Reset", "#6e7781"], pause: ["Paused", "#9a6700"], resume: ["Resumed", "#0b5cad"],
};
const ROWS = [
  { title: "steer", person: "human_steer", key: "steer" },
  { title: "throttle", person: "human_throttle", key: "throttle" },
  { title: "brake", person: "human_brake", key: "brake" },
  { title: "V(x)", key: "v", zero: true },
  { title: "λ", key: "lam", intervened: true },
  { title: "speed (km/h)", key: "speed", scale: 3.6 },
  { title: "margin (m)", key: "margin", zero: true },
];
const STYLE = [
  { person: "#6e7781", applied: "#0b5cad", line: "#0b5cad", dash: "solid", car: "#1f5fbf" },
  { person: "#d4a373", applied: "#e07a10", line: "#e07a10", dash: "dash", car: "#e07a10" },
];

const $ = (id) => document.getElementById(id);
const state = {
  runs: [], pos: 0, playing: false, speed: 1, rate: 30, firstFrameMs: null, shownTick: null,
  cursorTick: null, plotsReady: false, mapReady: false, scrubMs: [], windowsLoaded: 0,
  allLoaded: false, error: null,
};
window.hcsfReplay = state;

// --- where the steps come from ----------------------------------------------------------------

async function getJson(url) {
  const r = await fetch(url, { credentials: "include" });  // as the page's preloads ask
  if (!r.ok) throw new Error(`${url}: ${r.status} ${(await r.json().catch(() => ({}))).detail || ""}`);
  return r.json();
}

class ApiSource {
  // The served page: the API's header and windows, the drive view's track.
  header(id) { return getJson(`/api/v1/sessions/${id}`); }
  window(id, from, to) { return getJson(`/api/v1/sessions/${id}/steps?from=${from}&to=${to}`); }
  track() { return getJson("/drive/track.json"); }
}

class InlineSource {
  // A self-contained file: every step is in the page; windows are slices of it.
  constructor(data) { this.data = data; this.byId = new Map(data.runs.map((r) => [r.run.id, r])); }
  async header(id) { return this.byId.get(id); }
  async track() { return this.data.track; }
  async window(id, from, to) {
    const all = this.byId.get(id).columns_data;
    const lo = lowerBound(all.step, from), hi = lowerBound(all.step, to);
    const columns = {};
    for (const k of Object.keys(all)) columns[k] = all[k].slice(lo, hi);
    return { run_id: id, from, to, count: hi - lo, columns };
  }
}

function lowerBound(a, v) {
  let lo = 0, hi = a.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (a[m] < v) lo = m + 1; else hi = m; }
  return lo;
}

// --- one run's steps, filled window by window ---------------------------------------------------

class Run {
  constructor(header, source, index) {
    this.source = source;
    this.index = index;
    this.cols = {};
    this.loaded = new Set();
    this.pending = new Map();
    this.parts = new Map();
    this.update(header);
  }

  update(header) {
    this.header = header;
    this.meta = header.run;
    this.events = header.events;
    this.columns = header.columns;
    this.size(header.run.steps);
  }

  size(n) {
    // Columns of n ticks (NaN where not loaded), keeping what is loaded.
    if (n === this.n) return;
    const old = this.cols;
    this.cols = {};
    for (const c of this.columns) {
      const a = new Float64Array(n).fill(NaN);
      if (old[c]) a.set(old[c].subarray(0, Math.min(n, old[c].length)));
      this.cols[c] = a;
    }
    for (const w of [...this.loaded]) if ((w + 1) * WINDOW > (this.n || 0)) this.loaded.delete(w);
    this.n = n;
    this.windows = Math.ceil(n / WINDOW);
  }

  has(tick) { return tick >= 0 && tick < this.n && !Number.isNaN(this.cols.t[tick]); }

  load(w) {
    if (w < 0 || w >= this.windows || this.loaded.has(w)) return Promise.resolve();
    if (!this.pending.has(w)) {
      const job = this.source.window(this.meta.id, w * WINDOW, (w + 1) * WINDOW).then((win) => {
        this.fill(win);
        this.loaded.add(w);
        this.pending.delete(w);
        state.windowsLoaded++;
      });
      this.pending.set(w, job);
    }
    return this.pending.get(w);
  }

  part(tick) {
    // The few seconds around tick (NEAR each side), for a scrub to draw before its window comes.
    if (tick >= this.n || this.has(tick)) return Promise.resolve();
    const from = Math.max(0, tick - NEAR), to = Math.min(this.n, tick + NEAR + 1);
    if (!this.parts.has(from)) {
      const job = this.source.window(this.meta.id, from, to).then((win) => {
        this.fill(win);
        this.parts.delete(from);
      });
      this.parts.set(from, job);
    }
    return this.parts.get(from);
  }

  fill(win) {
    const steps = win.columns.step;
    for (const c of this.columns) {
      const from = win.columns[c], to = this.cols[c];
      for (let k = 0; k < steps.length; k++) {
        const i = steps[k];
        if (i < this.n) to[i] = from[k] === null ? NaN : from[k];
      }
    }
  }

  next(tick) {
    // The window to load next: the nearest not loaded at or after the playhead, else any.
    const here = Math.floor(tick / WINDOW);
    for (let w = here; w < this.windows; w++) if (!this.loaded.has(w)) return w;
    for (let w = 0; w < here; w++) if (!this.loaded.has(w)) return w;
    return null;
  }

  pose(pos) {
    // The car at a fractional tick: between two ticks, unless one is missing or a reset's jump.
    const i = Math.floor(pos), k = pos - i, c = this.cols;
    if (!this.has(i)) return null;
    const a = { x: c.x[i], y: c.y[i], yaw: c.heading[i] };
    if (k === 0 || !this.has(i + 1) || Math.hypot(c.x[i + 1] - a.x, c.y[i + 1] - a.y) > JUMP_M) return a;
    const turn = Math.atan2(Math.sin(c.heading[i + 1] - a.yaw), Math.cos(c.heading[i + 1] - a.yaw));
    return { x: a.x + (c.x[i + 1] - a.x) * k, y: a.y + (c.y[i + 1] - a.y) * k, yaw: a.yaw + turn * k };
  }
}

// --- start -------------------------------------------------------------------------------------

const first = new Map();  // run id → its first window, asked for at once

async function main() {
  // The served page carries its runs' headers (#replay-config); a file carries everything.
  state.marks = { page: performance.getEntriesByType("navigation")[0]?.responseEnd, script: performance.now() };
  const inline = $("replay-data");
  const source = inline ? new InlineSource(JSON.parse(inline.textContent)) : new ApiSource();
  const headers = inline ? source.data.runs : JSON.parse($("replay-config").textContent).runs;
  // The first few seconds (preloaded with the page) arrive while the scene is built.
  const firsts = Promise.all(headers.map((h) => source.window(h.run.id, 0, FIRST).then((w) => { first.set(h.run.id, w); })));
  const track = await source.track();
  state.marks.track = performance.now();
  state.track = track;
  state.runs = headers.map((h, i) => new Run(h, source, i));
  state.main = state.runs[0];
  state.rate = state.main.meta.control_rate_hz;
  const canvas = $("replay-scene");
  state.scene = new Scene(canvas, track, sizeOf(canvas));
  new ResizeObserver(() => { const s = sizeOf(canvas); state.scene.resize(s.width, s.height); drawScene(); }).observe(canvas);
  state.marks.scene = performance.now();
  await firsts;
  state.marks.fetched = performance.now();
  for (const run of state.runs) run.fill(first.get(run.meta.id));  // its window comes in the background
  if (drawScene()) state.firstFrameMs = performance.now();
  else { state.scene.draw(null, null); $("replay-loading").textContent = "No step is recorded yet."; }
  controls();
  listEvents();
  state.last = performance.now();
  requestAnimationFrame(frame);
  background();
  if (state.main.meta.status === "running" && !inline) setTimeout(poll, POLL_RUNNING_MS);
}

function plotlyReady() {
  // plotly.js: inlined in a self-contained file, else the package's copy, asked for now.
  if (window.Plotly) return Promise.resolve();
  return new Promise((resolve, reject) => {
    const script = document.createElement("script");
    script.src = "/vendor/plotly.min.js";
    script.onload = resolve;
    script.onerror = () => reject(new Error("plotly.js did not load"));
    document.head.append(script);
  });
}

function sizeOf(canvas) {
  return { width: Math.max(1, canvas.clientWidth), height: Math.max(1, canvas.clientHeight) };
}

async function background() {
  // Every window of every run, the nearest ahead of the playhead first; then the charts, drawn
  // once with every step (plotly.js is asked for only now: its parsing and first drawing are
  // long tasks that would hold back a scrub while the steps load).
  if (state.loading) return;
  state.loading = true;
  for (;;) {
    const run = state.runs.find((r) => r.next(state.pos) !== null);
    if (!run) break;
    while (state.scrubbing) await state.scrubbing;  // a scrub's few seconds go first
    await run.load(run.next(state.pos));
    $("replay-loading").textContent = `loading… ${loadedShare()} %`;
  }
  state.loading = false;
  $("replay-loading").textContent = "drawing the charts…";
  await plotlyReady();
  await Promise.all([drawPlots(), drawMap()]);
  $("replay-loading").textContent = "";
  state.allLoaded = true;
}

function loadedShare() {
  const total = state.runs.reduce((n, r) => n + r.windows, 0);
  const done = state.runs.reduce((n, r) => n + r.loaded.size, 0);
  return total ? Math.round((100 * done) / total) : 100;
}

async function poll() {
  // A run still running: take its new steps and events as they are recorded.
  const run = state.main;
  const header = await run.source.header(run.meta.id);
  run.update(header);
  $("replay-timeline").max = Math.max(0, run.n - 1);
  listEvents();
  background();
  if (header.run.status === "running") setTimeout(poll, POLL_RUNNING_MS);
  else $("replay-head").dataset.status = header.run.status;
}

// --- the player ----------------------------------------------------------------------------------

function controls() {
  const timeline = $("replay-timeline"), play = $("replay-play");
  timeline.max = Math.max(0, state.main.n - 1);
  timeline.addEventListener("input", () => seek(Number(timeline.value)));
  play.disabled = false;
  play.addEventListener("click", () => setPlaying(!state.playing));
  $("replay-speed").addEventListener("change", (e) => { state.speed = Number(e.target.value); });
  state.speed = Number($("replay-speed").value);
}

function setPlaying(on) {
  if (on && state.pos >= state.main.n - 1) state.pos = 0;
  state.playing = on;
  $("replay-play").textContent = on ? "Pause" : "Play";
  $("replay-play").dataset.playing = on ? "1" : "0";
  moveCursor(Math.floor(state.pos));
}

async function seek(tick) {
  // Show tick; resolves, with the milliseconds it took, once the scene, the plots' cursor and the
  // map show it (null when a newer scrub came meanwhile). A tick not loaded yet: the few seconds
  // around it first (a small request), drawn, and only then its window; the background asks for
  // nothing meanwhile (the server answers the part sooner, the frame is painted sooner).
  const started = performance.now();
  const main = state.main;
  tick = Math.max(0, Math.min(main.n - 1, Math.round(tick)));
  state.pos = tick;
  $("replay-timeline").value = tick;
  if (main.has(tick)) return show(tick, started);
  let release;
  const scrub = new Promise((resolve) => { release = resolve; });
  state.scrubbing = scrub;
  try {
    $("replay-loading").textContent = "loading this part…";
    await Promise.all(state.runs.map((r) => r.part(tick)));
    state.lastPartMs = performance.now() - started;
    return await show(tick, started);
  } finally {
    if (state.scrubbing === scrub) state.scrubbing = null;
    release();
    for (const r of state.runs) r.load(Math.floor(tick / WINDOW));
  }
}

async function show(tick, started) {
  // Draw tick (if it is still the one asked for) and wait for the browser to paint it.
  if (state.pos !== tick) return null;  // a newer scrub came meanwhile
  state.scene.lookYaw = null;  // the chase camera behind the car at once, not swinging round
  drawScene();
  moveCursor(tick);
  state.lastDrawnMs = performance.now() - started;
  await painted();
  const ms = performance.now() - started;
  state.scrubMs.push(ms);
  state.lastScrubMs = ms;
  return ms;
}
state.seek = seek;

function painted() {
  // Resolves once the browser has painted what was drawn (the frame after the next one starts).
  return new Promise((resolve) => requestAnimationFrame(() => setTimeout(resolve, 0)));
}

function frame(now) {
  const dt = Math.min(0.25, (now - state.last) / 1000);
  state.last = now;
  const main = state.main;
  if (state.playing) {
    const next = state.pos + dt * state.rate * state.speed;
    if (next >= main.n - 1) {
      state.pos = main.n - 1;
      setPlaying(false);
    } else if (!main.has(Math.floor(next) + 1)) {
      main.load(Math.floor((Math.floor(next) + 1) / WINDOW));  // wait here for its window
    } else {
      state.pos = next;
    }
    drawScene();
    $("replay-timeline").value = Math.floor(state.pos);
    moveCursor(Math.floor(state.pos));
  }
  requestAnimationFrame(frame);
}

function drawScene() {
  const main = state.main;
  const pose = main.pose(state.pos);
  if (!pose) return false;
  const other = state.runs[1] ? state.runs[1].pose(Math.min(state.pos, state.runs[1].n - 1)) : null;
  state.scene.draw(pose, other);
  const tick = Math.floor(state.pos), canvas = $("replay-scene");
  canvas.dataset.tick = tick;
  canvas.dataset.t = main.cols.t[tick].toFixed(3);
  state.shownTick = tick;
  $("replay-clock").textContent = clock(main.cols.t[tick]);
  readout(tick);
  return true;
}

function readout(tick) {
  const c = state.main.cols, el = $("replay-readout");
  const num = (v, d) => (Number.isNaN(v) ? "–" : v.toFixed(d));
  el.dataset.tick = tick;
  el.dataset.margin = num(c.margin[tick], 3);
  el.dataset.intervened = c.intervened[tick] ? "1" : "0";
  el.textContent = `step ${tick} · ${num(c.t[tick], 2)} s · ${num(c.speed[tick] * 3.6, 0)} km/h\n`
    + `margin ${num(c.margin[tick], 2)} m · V ${num(c.v[tick], 3)} · λ ${num(c.lam[tick], 3)}`
    + `${c.intervened[tick] ? " · the filter intervened" : ""}`;
}

function clock(seconds) {
  if (Number.isNaN(seconds)) return "–";
  const m = Math.floor(seconds / 60), s = seconds - 60 * m;
  return `${m}:${s < 10 ? "0" : ""}${s.toFixed(1)}`;
}

function moveCursor(tick) {
  // The plots' cursor and the map's cars at tick: elements over the charts, placed with the
  // charts' own axes (moving them redraws no chart).
  placeCursor(tick);
  placeCars(tick);
}

function placeCursor(tick) {
  const plots = $("replay-plots"), el = $("replay-cursor"), full = plots._fullLayout;
  if (!state.plotsReady || !full) return;
  const t = state.main.cols.t[tick], xa = full.xaxis, size = full._size;
  const px = xa._offset + xa.l2p(t);
  el.hidden = Number.isNaN(px) || px < size.l - 1 || px > size.l + size.w + 1;
  Object.assign(el.style, { left: `${px - 1}px`, top: `${size.t}px`, height: `${size.h}px` });
  el.dataset.t = plots.dataset.cursorT = t.toFixed(3);
  el.dataset.tick = plots.dataset.cursorTick = tick;
  state.cursorTick = tick;
}

function placeCars(tick) {
  const map = $("replay-map"), full = map._fullLayout, box = $("replay-map-cars");
  if (!state.mapReady || !full) return;
  while (box.children.length < state.runs.length) {
    const dot = document.createElement("span");
    dot.style.background = STYLE[box.children.length].car;
    box.append(dot);
  }
  state.runs.forEach((run, k) => {
    const i = Math.min(tick, run.n - 1), dot = box.children[k], x = run.cols.x[i], y = run.cols.y[i];
    dot.hidden = Number.isNaN(x);
    if (dot.hidden) return;
    dot.style.left = `${full.xaxis._offset + full.xaxis.l2p(x)}px`;
    dot.style.top = `${full.yaxis._offset + full.yaxis.l2p(y)}px`;
    dot.dataset.tick = i;
  });
}

function listEvents() {
  // The main run's events as buttons that scrub there, and marks on the timeline.
  const list = $("replay-events"), marks = $("replay-marks"), main = state.main;
  list.replaceChildren();
  marks.replaceChildren();
  for (const e of main.events) {
    const [name, colour] = EVENTS[e.kind] || [e.kind, "#888"];
    const li = document.createElement("li"), b = document.createElement("button");
    b.type = "button";
    b.dataset.kind = e.kind;
    b.dataset.step = e.step;
    b.style.setProperty("--event", colour);
    b.textContent = `${name}${e.kind === "lap" && e.value ? ` (${e.value.toFixed(1)} s)` : ""} · ${clock(e.t)}`;
    b.addEventListener("click", () => seek(e.step));
    li.append(b);
    list.append(li);
    const mark = document.createElement("span");
    mark.style.left = `${(100 * e.step) / Math.max(1, main.n - 1)}%`;
    mark.style.background = colour;
    mark.title = name;
    marks.append(mark);
  }
}

// --- the plots and the map ----------------------------------------------------------------------

function series(run, key, scale, lo, hi) {
  // Ticks lo..hi of a column for a chart: at most PLOT_POINTS buckets, each drawn by its lowest
  // and highest value in their order (no spike is lost); NaN (not loaded) breaks the line.
  const t = run.cols.t, y = run.cols[key], k = scale || 1, b = Math.max(1, Math.ceil((hi - lo) / PLOT_POINTS));
  const xs = [], ys = [];
  for (let s = lo; s < hi; s += b) {
    let low = -1, high = -1;
    for (let i = s; i < Math.min(hi, s + b); i++) {
      const v = y[i];
      if (Number.isNaN(v) || Number.isNaN(t[i])) continue;
      if (low < 0 || v < y[low]) low = i;
      if (high < 0 || v > y[high]) high = i;
    }
    if (low < 0) { xs.push(NaN); ys.push(NaN); continue; }
    const first = Math.min(low, high), last = Math.max(low, high);
    xs.push(t[first]); ys.push(y[first] * k);
    if (last !== first) { xs.push(t[last]); ys.push(y[last] * k); }
  }
  return { x: xs, y: ys };
}

function plotTicks() {
  // The ticks the charts show: all, or the zoomed range (then drawn in more detail).
  const n = Math.max(...state.runs.map((run) => run.n)), r = state.plotRange;
  if (!r) return [0, n];
  const lo = Math.max(0, Math.floor(r[0] * state.rate) - 2), hi = Math.min(n, Math.ceil(r[1] * state.rate) + 2);
  return lo < hi ? [lo, hi] : [0, n];
}

function zoomed(e) {
  if (e["xaxis.autorange"]) state.plotRange = null;
  else if (e["xaxis.range[0]"] !== undefined) state.plotRange = [e["xaxis.range[0]"], e["xaxis.range[1]"]];
  else if (e["xaxis.range"]) state.plotRange = e["xaxis.range"];
  else return;
  drawPlots();
}

function drawPlots() {
  // Seven rows on one time axis: the three inputs (the person's and the applied), V(x), λ with
  // the intervened ticks shaded, speed, margin; events as vertical lines; the cursor over them.
  const n = ROWS.length, gap = 0.025, h = (1 - gap * (n - 1)) / n;
  const [lo, hi] = plotTicks();
  const layout = {
    margin: { l: 62, r: 10, t: 30, b: 40 }, showlegend: true, hovermode: false, uirevision: "replay",
    legend: { orientation: "h", y: 1, x: 0, yanchor: "bottom", font: { size: 11 } },
    xaxis: { title: { text: "session time (s)" }, anchor: `y${n}` },
  };
  const traces = [];
  ROWS.forEach((row, r) => {
    const axis = r === 0 ? "y" : `y${r + 1}`, top = 1 - r * (h + gap);
    layout[`yaxis${r === 0 ? "" : r + 1}`] = { title: { text: row.title, font: { size: 11 } },
      domain: [top - h, top], zeroline: Boolean(row.zero) };
    state.runs.forEach((run, k) => {
      const style = STYLE[k], who = k === 0 ? "" : ` (run ${run.meta.id})`, end = Math.min(hi, run.n);
      const line = (key, scale, name, colour, width, legend) => traces.push({
        ...series(run, key, scale, lo, end), name, type: "scatter", mode: "lines", xaxis: "x",
        yaxis: axis, showlegend: legend, line: { color: colour, width, dash: style.dash }, legendgroup: name });
      if (row.person) {
        line(row.person, 1, `the person's input${who}`, style.person, 1, r === 0);
        line(row.key, 1, `the applied input${who}`, style.applied, 1.3, r === 0);
      } else {
        if (row.intervened && k === 0) traces.push({ ...series(run, "intervened", 1, lo, end),
          name: "intervened", type: "scatter", mode: "lines", xaxis: "x", yaxis: axis,
          line: { width: 0, shape: "hv" }, fill: "tozeroy", fillcolor: "rgba(180, 35, 24, 0.22)", showlegend: true });
        line(row.key, row.scale, `${row.title}${who}`, style.line, 1.3, false);
      }
    });
  });
  layout.shapes = state.main.events.map((e) => ({ type: "line", xref: "x", yref: "paper", x0: e.t, x1: e.t,
    y0: 0, y1: 1, line: { color: (EVENTS[e.kind] || [0, "#888"])[1], width: 1, dash: e.kind === "lap" ? "dot" : "solid" } }));
  const plots = $("replay-plots");
  const first = !state.plotsReady;
  const done = first ? Plotly.newPlot(plots, traces, layout, { displaylogo: false }) : Plotly.react(plots, traces, layout);
  return done.then(() => {
    if (first) {
      state.plotsReady = true;
      state.plotsReadyMs = performance.now();
      plots.on("plotly_relayout", zoomed);
      plots.on("plotly_afterplot", () => placeCursor(Math.floor(state.pos)));
    }
    placeCursor(Math.floor(state.pos));
  });
}

function splitPath(run) {
  // The path as two traces, the driver's own ticks and the filter's, joined where they meet.
  const own = { x: [], y: [] }, stepped = { x: [], y: [] }, c = run.cols;
  let prev = null, px = 0, py = 0;
  const gap = () => { for (const p of [own, stepped]) { p.x.push(NaN); p.y.push(NaN); } };
  for (let i = 0; i < run.n; i += MAP_EVERY) {
    const x = c.x[i], y = c.y[i], k = c.intervened[i] > 0;
    if (Number.isNaN(x) || (prev !== null && Math.hypot(x - px, y - py) > JUMP_M)) { gap(); prev = null; if (Number.isNaN(x)) continue; }
    const into = k ? stepped : own, other = k ? own : stepped;
    if (prev !== null && prev !== k) { other.x.push(x, NaN); other.y.push(y, NaN); into.x.push(px); into.y.push(py); }
    into.x.push(x);
    into.y.push(y);
    prev = k; px = x; py = y;
  }
  return { own, stepped };
}

function drawMap() {
  const track = state.track, traces = [
    { x: [...track.centre.x, track.centre.x[0]], y: [...track.centre.y, track.centre.y[0]], name: "track",
      type: "scatter", mode: "lines", line: { color: "#d0d4d8", width: 9 }, hoverinfo: "skip" },
  ];
  state.runs.forEach((run, k) => {
    const path = splitPath(run), who = k === 0 ? "" : ` (run ${run.meta.id})`;
    traces.push({ ...path.own, name: `driver's own${who}`, type: "scatter", mode: "lines",
      line: { color: k === 0 ? "#0b5cad" : "#e0a060", width: 1.6, dash: STYLE[k].dash } });
    traces.push({ ...path.stepped, name: `filter intervened${who}`, type: "scatter", mode: "lines",
      line: { color: k === 0 ? "#d1242f" : "#a0522d", width: 2.4, dash: STYLE[k].dash } });
  });
  const layout = {
    margin: { l: 4, r: 4, t: 4, b: 4 }, hovermode: false, showlegend: true,
    legend: { x: 1, xanchor: "right", y: 1, bgcolor: "rgba(255,255,255,0.8)", font: { size: 11 } },
    xaxis: { visible: false }, yaxis: { visible: false, scaleanchor: "x" },
  };
  const map = $("replay-map");
  Object.assign(layout, { width: map.clientWidth, height: map.clientHeight });
  const done = state.mapReady ? Plotly.react(map, traces, layout) : Plotly.newPlot(map, traces, layout, { displaylogo: false, staticPlot: true });
  return done.then(() => { state.mapReady = true; placeCars(Math.floor(state.pos)); });
}

main().catch((err) => {
  state.error = String(err && err.message || err);
  $("replay-loading").textContent = `The replay could not start: ${state.error}`;
});
