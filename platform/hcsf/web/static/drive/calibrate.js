// The once-per-rig calibration: which gamepad axis is the wheel, the throttle and the brake,
// their raw ends, and the dead zones; posted to /drive/calibration (stored with the rig).
import { fromGamepad } from "./input.js";

const STEPS = ["centre", "left", "right", "throttle", "brake"];
const $ = (id) => document.getElementById(id);
let step = 0, rest = null, readings = {}, pad = null, saved = null;

function firstPad() {
  const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()) : [];
  return pads.find((p) => p && p.connected !== false) || null;
}

function axes() { return Array.from(pad.axes); }

function mostMoved(from, to, skip) {
  // The axis that moved most between two readings (skipping axes already taken).
  let best = -1, by = 0;
  to.forEach((v, i) => {
    if (skip.includes(i)) return;
    const d = Math.abs(v - from[i]);
    if (d > by) { best = i; by = d; }
  });
  return { axis: best, moved: by };
}

function instruct() {
  const items = document.querySelectorAll("#steps li");
  items.forEach((li, i) => li.classList.toggle("current", i === step));
  $("instruction").textContent = step < STEPS.length
    ? `Step ${step + 1} of ${STEPS.length}: ${items[step].textContent}`
    : "Calibration saved.";
}

async function next() {
  pad = firstPad();
  if (!pad) { $("result").textContent = "No gamepad seen: turn the wheel or press a pedal first."; return; }
  const now = axes();
  const name = STEPS[step];
  if (name === "centre") { rest = now; readings = { centre: now }; }
  else readings[name] = now;
  step++;
  if (step === STEPS.length) await save(); else { $("result").textContent = ""; instruct(); }
}

function build() {
  const c = rest;
  const steerL = mostMoved(c, readings.left, []);
  const steerR = mostMoved(c, readings.right, []);
  if (steerL.axis !== steerR.axis) throw new Error("the left and right locks moved different axes: start again");
  const s = steerL.axis;
  const thr = mostMoved(c, readings.throttle, [s]);
  const brk = mostMoved(c, readings.brake, [s, thr.axis]);
  for (const [what, m] of [["wheel", steerL], ["throttle", thr], ["brake", brk]]) {
    if (m.axis < 0 || m.moved < 0.2) throw new Error(`the ${what} hardly moved any axis: start again`);
  }
  const dzSteer = Number($("dz-steer").value), dzPedal = Number($("dz-pedal").value);
  return {
    device: pad.id,
    steer: { axis: s, left: readings.left[s], centre: c[s], right: readings.right[s], dead_zone: dzSteer },
    throttle: { axis: thr.axis, released: c[thr.axis], pressed: readings.throttle[thr.axis], dead_zone: dzPedal },
    brake: { axis: brk.axis, released: c[brk.axis], pressed: readings.brake[brk.axis], dead_zone: dzPedal },
  };
}

async function save() {
  let body;
  try { body = build(); } catch (err) { $("result").textContent = err.message; step = 0; instruct(); return; }
  const csrf = document.querySelector('meta[name="csrf"]').content;
  const r = await fetch("/drive/calibration", {
    method: "POST", credentials: "same-origin",
    headers: { "Content-Type": "application/json", "X-CSRF-Token": csrf }, body: JSON.stringify(body),
  });
  const answer = await r.json();
  if (!r.ok) { $("result").textContent = answer.error || `refused (${r.status})`; step = 0; instruct(); return; }
  saved = body;
  $("result").textContent = `Saved: wheel on axis ${body.steer.axis}, throttle on axis ${body.throttle.axis}` +
    `${body.throttle.pressed < body.throttle.released ? " (inverted)" : ""}, brake on axis ${body.brake.axis}` +
    `${body.brake.pressed < body.brake.released ? " (inverted)" : ""}.`;
  $("result").classList.add("saved");
  instruct();
}

function live() {
  const p = firstPad();
  if (p) {
    $("device").textContent = `Gamepad: ${p.id} (${p.axes.length} axes)`;
    if (saved) {
      const [s, t, b] = fromGamepad(p, saved);
      $("live-steer").textContent = s.toFixed(2);
      $("live-throttle").textContent = t.toFixed(2);
      $("live-brake").textContent = b.toFixed(2);
    }
  }
  requestAnimationFrame(live);
}

$("next").addEventListener("click", () => next());
$("restart").addEventListener("click", () => { step = 0; readings = {}; $("result").textContent = ""; instruct(); });
instruct();
requestAnimationFrame(live);
