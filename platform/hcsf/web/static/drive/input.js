// The driver's input as absolute [steer, throttle, brake] in [-1, 1]: steer +1 = full lock
// left; pedals -1 released, +1 fully pressed (docs/rig.md). A calibrated wheel and pedals
// (Gamepad API) when one is connected, else the keyboard.

// --- a calibrated gamepad ------------------------------------------------------------------

export function steerOf(raw, axis) {
  // Wheel reading -> [-1, 1], +1 at the left lock, with the dead zone around the centre.
  const d = raw - axis.centre;
  const toLeft = (axis.left - axis.centre) !== 0 && Math.sign(d) === Math.sign(axis.left - axis.centre);
  let s = toLeft ? d / (axis.left - axis.centre) : -d / (axis.right - axis.centre);
  s = clamp(s, -1, 1);
  const dz = axis.dead_zone;
  if (Math.abs(s) <= dz) return 0;
  return Math.sign(s) * (Math.abs(s) - dz) / (1 - dz);
}

export function pedalOf(raw, axis) {
  // Pedal reading -> [-1, 1], -1 released; an inverted axis (pressed < released) works alike.
  let p = clamp((raw - axis.released) / (axis.pressed - axis.released), 0, 1);
  const dz = axis.dead_zone;
  p = p <= dz ? 0 : (p - dz) / (1 - dz);
  return 2 * p - 1;
}

export function fromGamepad(pad, cal) {
  const a = pad.axes;
  return [steerOf(a[cal.steer.axis] ?? cal.steer.centre, cal.steer),
          pedalOf(a[cal.throttle.axis] ?? cal.throttle.released, cal.throttle),
          pedalOf(a[cal.brake.axis] ?? cal.brake.released, cal.brake)];
}

export function findPad(device) {
  // The connected gamepad the calibration was made with (by its id), else none.
  const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()) : [];
  return pads.find((p) => p && p.connected !== false && p.id === device) || null;
}

// --- the keyboard --------------------------------------------------------------------------

const LEFT = ["ArrowLeft", "KeyA"], RIGHT = ["ArrowRight", "KeyD"];
const THROTTLE = ["ArrowUp", "KeyW"], BRAKE = ["ArrowDown", "KeyS"];
const STEER_RATE = 2.5;   // per second toward a held lock
const RETURN_RATE = 4.0;  // per second back to the centre once released

export class Keyboard {
  constructor(onChange) {
    this.down = new Set();
    this.steer = 0;
    this.changedAt = performance.timeOrigin + performance.now();
    const key = (e, pressed) => {
      const all = [...LEFT, ...RIGHT, ...THROTTLE, ...BRAKE];
      if (!all.includes(e.code)) return;
      e.preventDefault();
      if (pressed === this.down.has(e.code)) return;  // auto-repeat
      if (pressed) this.down.add(e.code); else this.down.delete(e.code);
      this.changedAt = performance.timeOrigin + e.timeStamp;
      onChange();
    };
    window.addEventListener("keydown", (e) => key(e, true));
    window.addEventListener("keyup", (e) => key(e, false));
    window.addEventListener("blur", () => { this.down.clear(); onChange(); });
  }

  held(codes) { return codes.some((c) => this.down.has(c)); }

  read(dt) {
    // Steering ramps toward the held lock and returns to the centre; pedals are on or off.
    const target = (this.held(LEFT) ? 1 : 0) - (this.held(RIGHT) ? 1 : 0);
    const rate = target === 0 ? RETURN_RATE : STEER_RATE;
    const step = rate * Math.min(dt, 0.1);
    this.steer += clamp(target - this.steer, -step, step);
    return [this.steer, this.held(THROTTLE) ? 1 : -1, this.held(BRAKE) ? 1 : -1];
  }
}

export function clamp(v, lo, hi) {
  return Math.min(hi, Math.max(lo, v));
}
