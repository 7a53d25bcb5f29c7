// The drive view's 3D scene, drawn in a worker of its own on the page's canvas (an
// OffscreenCanvas that drive.js hands over). WebGL in software (a PC without a GPU) takes tens
// of milliseconds a frame; on the page's main thread that work held back every key event
// until the frame was done. Here it delays nothing but the picture. drive.js posts
//   {type: "init", canvas, track, width, height}, {type: "size", width, height},
//   {type: "camera"} and, on each of its animation frames, {type: "pose", pose, opponent};
// this worker draws the newest pose once per display frame, adapts its resolution to its own
// frame rate, and posts back {type: "drawn", drawn, fps, frameMs} twice a second
// (or {type: "error", message} if the scene cannot start). See docs/drive.md.
import { Scene } from "./scene.js";

const REPORT_MS = 500;
const nextFrame = self.requestAnimationFrame
  ? (f) => self.requestAnimationFrame(f)
  : (f) => setTimeout(() => f(performance.now()), 16);

let scene = null, latest = null, pending = false;
let drawn = 0, fps = 0, last = null, frameMs = [];

onmessage = (e) => {
  const msg = e.data;
  try {
    if (msg.type === "init") start(msg);
    else if (msg.type === "size" && scene) scene.resize(msg.width, msg.height);
    else if (msg.type === "camera" && scene) scene.toggleCamera();
    else if (msg.type === "pose") { latest = msg; schedule(); }
  } catch (err) {
    postMessage({ type: "error", message: String(err && err.message || err) });
  }
};

function start(msg) {
  scene = new Scene(msg.canvas, msg.track, { width: msg.width, height: msg.height });
  setInterval(report, REPORT_MS);
  setInterval(() => scene.adapt(fps), 1000);
  schedule();
}

function schedule() {
  if (pending || !scene) return;
  pending = true;
  nextFrame(draw);
}

function draw(now) {
  pending = false;
  const pose = latest ? latest.pose : null, opponent = latest ? latest.opponent : null;
  scene.draw(pose, opponent);
  drawn++;
  if (last !== null) {
    const dt = now - last;
    frameMs.push(dt);
    fps = fps ? fps * 0.9 + (dt > 0 ? 100 / dt : 0) : 1000 / Math.max(dt, 1);
  }
  last = now;
  schedule();  // the picture goes on at the display's rate; each frame takes the newest pose
}

function report() {
  postMessage({ type: "drawn", drawn, fps: Math.round(fps * 10) / 10, frameMs });
  frameMs = [];
}
