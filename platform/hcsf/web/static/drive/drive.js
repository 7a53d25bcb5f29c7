// The drive view: the session's screens, the scene at the display's rate with the 30 Hz
// states interpolated, the HUD, the visual cues, and the driver's input sent over the
// WebSocket on every animation frame (and at once on a key press). The socket lives in a
// worker (link.js), on timers of its own; the 3D scene is drawn in another (render.js) where
// the browser can hand it the canvas, so that slow WebGL never holds back a key event.
// See docs/drive.md.
import { Scene, wrap } from "./scene.js";
import { Keyboard, findPad, fromGamepad } from "./input.js";

const INTERP_DELAY_S = 0.05;   // draw this far behind the newest state: 1.5 ticks at 30 Hz
const RESET_JUMP_M = 20;       // a jump this long between ticks is a reset: never interpolated
const CUE_SCALE = 0.2;         // arrow length per unit of modification, × min(width, height)
const FAILURE_SHOW_MS = 2500;
const FAILURES = { out_of_track: "Off track", collision: "Collision" };

const $ = (id) => document.getElementById(id);
const state = {
  status: null, frames: [], offsets: [], link: null, linkUp: false, refused: false,
  calibration: null, scene: null, fps: 0, rendered: 0, cue: null, failureUntil: 0,
  lastDraw: performance.now(), source: "keyboard", pose: null, frameMs: [], pageFrames: 0,
  pageFps: 0, renderer: null,
};
// rendered, fps and frameMs are the 3D scene's (drawn frames); pageFrames and pageFps this
// thread's animation frames (HUD, cues, input), which a slow scene no longer slows.
window.hcsfDrive = state;  // read by the tests and the benchmark

async function main() {
  const [track, cal] = await Promise.all([getJson("/drive/track.json"), getJson("/drive/calibration.json")]);
  state.calibration = cal.calibration;
  state.scene = makeView($("scene"), track);
  if (new URLSearchParams(location.search).get("camera") === "first-person") state.scene.toggleCamera();
  state.keyboard = new Keyboard(() => sendInput(0));
  window.addEventListener("keydown", (e) => { if (e.code === "KeyC" && !e.repeat) state.scene.toggleCamera(); });
  connect();
  setInterval(() => sendInput(0), 200);   // inputs go on where frames are throttled
  setInterval(reportFps, 1000);
  requestAnimationFrame(frame);
}

async function getJson(url) {
  const r = await fetch(url, { credentials: "same-origin" });
  if (!r.ok) throw new Error(`${url}: ${r.status}`);
  return r.json();
}

// --- the link --------------------------------------------------------------------------------

function connect() {
  // The worker keeps the link (keep-alive, watchdog, reconnection) whatever this thread's pace.
  const link = new Worker(new URL("./link.js", import.meta.url));
  state.link = link;
  link.onmessage = (e) => received(e.data);
  link.postMessage({ type: "start", url: `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/drive/ws` });
}

function received(msg) {
  if (msg.type === "frame") return addFrame(msg);
  if (msg.type === "link") {
    state.linkUp = msg.up;
    $("connection").hidden = msg.up || state.refused;
    if (msg.at) state.linkLostAt = msg.at;  // the banner is up: the worker saw silence then (epoch ms)
    return;
  }
  if (msg.type === "status") return showStatus(msg);
  if (msg.type === "refused") {
    state.refused = true;
    $("refused-text").textContent = msg.message;
    show("screen-refused");
  }
}

function currentInput(dt) {
  const cal = state.calibration;
  const pad = cal ? findPad(cal.device) : null;
  if (pad) {
    state.source = "wheel";
    return { u: fromGamepad(pad, cal), ts: performance.timeOrigin + (pad.timestamp || performance.now()) };
  }
  state.source = "keyboard";
  return { u: state.keyboard.read(dt), ts: state.keyboard.changedAt };
}

function sendInput(dt) {
  const input = currentInput(dt);
  state.input = input.u;
  if (!state.link || !state.linkUp) return;
  const u = input.u.map((v) => Math.round(v * 1e4) / 1e4);
  state.link.postMessage({ type: "input", u, ts: Math.round(input.ts * 10) / 10 });
}

function reportFps() {
  if (state.scene) state.scene.adapt();
  if (state.link) state.link.postMessage({ type: "stats", fps: Math.round(state.fps * 10) / 10 });
}

// --- the 3D scene: in a worker where the browser can, else on this thread ---------------------

function viewport() {
  return { width: window.innerWidth, height: window.innerHeight };
}

function makeView(canvas, track) {
  // ?renderer=page draws on this thread even where a worker could (the benchmark's baseline).
  const onPage = new URLSearchParams(location.search).get("renderer") === "page";
  if (!onPage && canvas.transferControlToOffscreen && window.Worker) return new WorkerView(canvas, track);
  return new LocalView(canvas, track);
}

class WorkerView {
  // The scene in render.js: draw() posts the pose; the worker reports what it drew.
  constructor(canvas, track) {
    state.renderer = "worker";
    this.worker = new Worker(new URL("./render.js", import.meta.url), { type: "module" });
    this.worker.onmessage = (e) => this.received(e.data);
    this.worker.onerror = (e) => failed(e.message || "the scene's worker did not start");
    const offscreen = canvas.transferControlToOffscreen();
    this.worker.postMessage({ type: "init", canvas: offscreen, track, ...viewport() }, [offscreen]);
    window.addEventListener("resize", () => this.worker.postMessage({ type: "size", ...viewport() }));
  }

  received(msg) {
    if (msg.type === "error") return failed(msg.message);
    state.rendered = msg.drawn;
    state.fps = msg.fps;
    state.frameMs.push(...msg.frameMs);
    if (state.frameMs.length > 1200) state.frameMs.splice(0, state.frameMs.length - 1200);
  }

  draw(pose, opponent) { this.worker.postMessage({ type: "pose", pose, opponent }); }
  toggleCamera() { this.worker.postMessage({ type: "camera" }); }
  adapt() {}  // the worker adapts its resolution to its own frame rate
}

class LocalView {
  // The scene on this thread (a browser without OffscreenCanvas): drawn in frame().
  constructor(canvas, track) {
    state.renderer = "page";
    this.scene = new Scene(canvas, track, viewport());
    window.addEventListener("resize", () => { const v = viewport(); this.scene.resize(v.width, v.height); });
  }

  draw(pose, opponent) {
    this.scene.draw(pose, opponent);
    state.rendered++;
    state.fps = state.pageFps;
    state.frameMs.push(state.lastFrameMs);
    if (state.frameMs.length > 1200) state.frameMs.shift();
  }

  toggleCamera() { this.scene.toggleCamera(); }
  adapt() { this.scene.adapt(state.fps); }
}

function failed(message) {
  $("waiting-text").textContent = `The drive view could not start: ${message}`;
  show("screen-waiting");
}

// --- the session's screens ------------------------------------------------------------------

const SCREENS = ["screen-waiting", "screen-briefing", "screen-paused", "screen-finished", "screen-ended", "screen-refused"];

function show(id) {
  for (const s of SCREENS) $(s).hidden = s !== id;
  $("hud").hidden = id !== null && id !== "screen-paused";
}

function showStatus(msg) {
  if (msg.started !== state.started) {
    // Another session (the next participant's): its steps count from 0 again, so the last
    // session's frames would hide its first ones (a frozen car): start from an empty buffer.
    state.started = msg.started;
    state.frames = [];
    state.offsets = [];
  }
  const changed = state.status !== msg.status;
  state.status = msg.status;
  state.message = msg.message;
  if (changed) state.offsets = [];  // the schedule restarts after a pause: re-learn its offset
  switch (msg.status) {
    case "idle":
      $("waiting-text").textContent = "The experimenter will start your session.";
      return show("screen-waiting");
    case "countdown": {
      $("briefing-title").textContent = `Session ${msg.session}`;
      $("briefing-text").textContent = msg.briefing || "";
      $("controls-hint").textContent = state.source === "wheel" ? "Drive with the wheel and pedals."
        : "Keyboard: arrow keys (or W A S D) to steer, accelerate and brake.";
      const m = /starts in (\d+)/.exec(msg.message || "");
      $("countdown").textContent = m ? m[1] : "Get ready";
      return show("screen-briefing");
    }
    case "running":
      return show(null);
    case "paused":
      $("paused-text").textContent = "Please wait for the experimenter. " + (msg.message || "");
      return show("screen-paused");
    case "finished":
      return show("screen-finished");
    default:  // aborted, failed
      $("ended-text").textContent = msg.message || "";
      return show("screen-ended");
  }
}

// --- states and interpolation ---------------------------------------------------------------

function addFrame(f) {
  f.recv = performance.now();
  const frames = state.frames;
  if (frames.length && f.step <= frames[frames.length - 1].step) return;
  frames.push(f);
  if (frames.length > 90) frames.shift();
  state.offsets.push(f.recv - f.t * 1000);
  if (state.offsets.length > 60) state.offsets.shift();
  if (f.failure) {
    $("failure").textContent = `${FAILURES[f.failure] || "Failure"}: the car is reset`;
    $("failure").hidden = false;
    state.failureUntil = f.recv + FAILURE_SHOW_MS;
  }
}

function sample(now) {
  // The state at (estimated session time now − the interpolation delay), between two ticks.
  const frames = state.frames;
  if (!frames.length) return null;
  const offset = Math.min(...state.offsets);
  const t = (now - offset) / 1000 - INTERP_DELAY_S;
  let i = frames.length - 1;
  while (i > 0 && frames[i].t > t) i--;
  const a = frames[i], b = frames[Math.min(i + 1, frames.length - 1)];
  if (a === b || t <= a.t) return { frame: a, pose: a, opponent: opp(a.opponent) };
  const k = Math.min(1, (t - a.t) / (b.t - a.t));
  if (Math.hypot(b.x - a.x, b.y - a.y) > RESET_JUMP_M) {
    const f = k < 0.5 ? a : b;
    return { frame: f, pose: f, opponent: opp(f.opponent) };
  }
  const pose = { x: a.x + (b.x - a.x) * k, y: a.y + (b.y - a.y) * k, yaw: a.yaw + wrap(b.yaw - a.yaw) * k };
  let opponent = opp(a.opponent);
  const ob = opp(b.opponent);
  if (opponent && ob && Math.hypot(ob.x - opponent.x, ob.y - opponent.y) < RESET_JUMP_M) {
    opponent = { x: opponent.x + (ob.x - opponent.x) * k, y: opponent.y + (ob.y - opponent.y) * k,
                 yaw: opponent.yaw + wrap(ob.yaw - opponent.yaw) * k };
  }
  return { frame: k < 0.5 ? a : b, pose, opponent, speed: a.speed + (b.speed - a.speed) * k };
}

function opp(o) {
  return o ? { x: o[0], y: o[1], yaw: o[2] } : null;
}

// --- one animation frame ----------------------------------------------------------------------

function frame(now) {
  const dt = (now - state.lastDraw) / 1000;
  state.lastDraw = now;
  state.pageFps = state.pageFps ? state.pageFps * 0.9 + (dt > 0 ? 0.1 / dt : 0) : 60;
  state.lastFrameMs = dt * 1000;
  sendInput(dt);
  const s = sample(now);
  if (s) {
    state.pose = s.pose;
    state.scene.draw(s.pose, s.opponent);
    hud(s.frame, s.speed ?? s.frame.speed);
    // The cues shown belong to this tick only while the session runs (never on other screens).
    const running = state.status === "running";
    state.cueStep = running ? s.frame.step : null;
    cues(running ? s.frame.cue : null);
  } else {
    state.scene.draw(null, null);
    state.cueStep = null;  // no frame drawn: the cleared cues belong to no tick
    cues(null);
  }
  if (state.failureUntil && now > state.failureUntil) { $("failure").hidden = true; state.failureUntil = 0; }
  $("input-source").textContent = state.source === "wheel" ? "wheel" : "keyboard";
  state.pageFrames++;
  requestAnimationFrame(frame);
}

function hud(f, speed) {
  $("hud-speed").textContent = Math.round(speed * 3.6);
  $("hud-lap").textContent = f.lap;
  $("hud-laptime").textContent = clock(f.lap_time, 1);
  $("hud-timeleft").textContent = clock(Math.ceil(f.time_left), 0);
}

function clock(seconds, decimals) {
  const m = Math.floor(seconds / 60), s = seconds - 60 * m;
  const text = s.toFixed(decimals);
  return `${m}:${s < 10 ? "0" : ""}${text}`;
}

function cues(cue) {
  // Horizontal: the steering modification (+ = further left); vertical: the longitudinal one
  // (+ = more throttle or less brake). Each arrow is as long as its modification, on one scale.
  state.cue = cue;
  const unit = CUE_SCALE * Math.min(window.innerWidth, window.innerHeight);
  state.cueUnit = unit;
  arrow($("cue-steer"), cue ? cue[0] : 0, unit, "left", "right");
  arrow($("cue-pedal"), cue ? cue[1] : 0, unit, "up", "down");
}

function arrow(el, value, unit, positive, negative) {
  const length = Math.abs(value) * unit;
  if (length < 1) { el.hidden = true; return; }
  const dir = value > 0 ? positive : negative;
  const head = Math.min(18, length * 0.6);
  const shaft = length - head;
  const horizontal = el.classList.contains("horizontal");
  el.className = `cue ${horizontal ? "horizontal" : "vertical"} ${dir}`;
  el.dataset.direction = dir;
  el.dataset.value = value.toFixed(4);
  el.dataset.length = length.toFixed(1);
  const [sh, hd] = el.children;
  const side = "14px";
  if (horizontal) {
    sh.style.width = `${shaft}px`;
    hd.style.borderWidth = `${side} ${dir === "right" ? 0 : head}px ${side} ${dir === "right" ? head : 0}px`;
    hd.style.borderLeftColor = dir === "right" ? "#ffd21f" : "transparent";
    hd.style.borderRightColor = dir === "left" ? "#ffd21f" : "transparent";
    el.style.width = `${length}px`;
  } else {
    sh.style.height = `${shaft}px`;
    hd.style.borderWidth = `${dir === "down" ? head : 0}px ${side} ${dir === "up" ? head : 0}px ${side}`;
    hd.style.borderTopColor = dir === "down" ? "#ffd21f" : "transparent";
    hd.style.borderBottomColor = dir === "up" ? "#ffd21f" : "transparent";
    el.style.height = `${length}px`;
  }
  el.hidden = false;
}

main().catch((err) => failed(err.message));
