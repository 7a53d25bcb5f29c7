// The drive view's 3D scene (three.js, vendored): the track, the reference path's arrowheads,
// the ego car and the opponent, seen from a chase or a first-person camera.
// World frame: the simulator's plane (x, y in metres) with z up.
import * as THREE from "./vendor/three/three.module.js";

const EGO = { length: 4.6, width: 2.0, height: 1.15, colour: 0x1f5fbf };
const OPPONENT = { length: 3.95, width: 1.74, height: 1.2, colour: 0xe07a10 };
const ACCELERATE = 0x16c60c;  // the paper's green arrowheads: accelerate
const BRAKE = 0xe3170a;       // red: brake

export class Scene {
  // canvas: an HTMLCanvasElement or an OffscreenCanvas (render.js); size: its CSS pixels.
  constructor(canvas, track, size) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, powerPreference: "high-performance" });
    this.scale = 1;  // the render resolution: lowered while frames come too slowly (adapt)
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x9cc3ea);
    this.camera = new THREE.PerspectiveCamera(65, 1, 0.3, 1500);
    this.camera.up.set(0, 0, 1);
    this.mode = "chase";
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x445533, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.4);
    sun.position.set(80, -60, 200);
    this.scene.add(sun);
    this.addGround(track);
    this.addRoad(track);
    this.addArrowheads(track.reference);
    this.ego = car(EGO);
    this.opponent = car(OPPONENT);
    this.opponent.visible = false;
    this.scene.add(this.ego, this.opponent);
    this.lookYaw = null;
    this.resize(size.width, size.height);
  }

  resize(w, h) {
    this.size = { width: w, height: h };
    this.renderer.setPixelRatio(this.scale);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  addGround(track) {
    const xs = track.centre.x, ys = track.centre.y;
    const cx = (Math.min(...xs) + Math.max(...xs)) / 2, cy = (Math.min(...ys) + Math.max(...ys)) / 2;
    const size = Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys)) + 1200;
    const ground = new THREE.Mesh(new THREE.PlaneGeometry(size, size),
      new THREE.MeshBasicMaterial({ color: 0x4f8a3a }));
    ground.position.set(cx, cy, -0.05);
    this.scene.add(ground);
  }

  addRoad(track) {
    // A closed triangle strip between the left and right edges, and white edge lines.
    const n = track.centre.x.length;
    const road = new Float32Array(n * 6), left = [], right = [];
    for (let i = 0; i < n; i++) {
      const x = track.centre.x[i], y = track.centre.y[i], h = track.heading[i];
      const nx = -Math.sin(h), ny = Math.cos(h);
      const lx = x + track.width_left[i] * nx, ly = y + track.width_left[i] * ny;
      const rx = x - track.width_right[i] * nx, ry = y - track.width_right[i] * ny;
      road.set([lx, ly, 0, rx, ry, 0], i * 6);
      left.push(new THREE.Vector3(lx, ly, 0.02));
      right.push(new THREE.Vector3(rx, ry, 0.02));
    }
    const index = [];
    for (let i = 0; i < n; i++) {
      const j = (i + 1) % n, a = 2 * i, b = 2 * i + 1, c = 2 * j, d = 2 * j + 1;
      index.push(a, b, c, b, d, c);
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(road, 3));
    geometry.setIndex(index);
    geometry.computeVertexNormals();
    const mesh = new THREE.Mesh(geometry, new THREE.MeshBasicMaterial({ color: 0x55585c, side: THREE.DoubleSide }));
    mesh.position.z = 0.01;
    this.scene.add(mesh);
    const white = new THREE.LineBasicMaterial({ color: 0xffffff });
    for (const edge of [left, right]) {
      this.scene.add(new THREE.LineLoop(new THREE.BufferGeometry().setFromPoints(edge), white));
    }
  }

  addArrowheads(ref) {
    // One flat chevron per reference point, pointing along the path, green or red; one mesh.
    const shape = [[1.6, 0], [-0.9, 1.1], [-0.3, 0], [-0.9, -1.1]];  // metres, x forward
    const tris = [[0, 1, 2], [0, 2, 3]];
    const n = ref.x.length;
    const pos = new Float32Array(n * 6 * 3), col = new Float32Array(n * 6 * 3);
    const green = new THREE.Color(ACCELERATE), red = new THREE.Color(BRAKE);
    let k = 0;
    for (let i = 0; i < n; i++) {
      const c = Math.cos(ref.heading[i]), s = Math.sin(ref.heading[i]);
      const colour = ref.phase[i] < 0 ? red : green;
      for (const tri of tris) {
        for (const v of tri) {
          const [px, py] = shape[v];
          pos.set([ref.x[i] + c * px - s * py, ref.y[i] + s * px + c * py, 0.05], k * 3);
          col.set([colour.r, colour.g, colour.b], k * 3);
          k++;
        }
      }
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(pos, 3));
    geometry.setAttribute("color", new THREE.BufferAttribute(col, 3));
    this.scene.add(new THREE.Mesh(geometry, new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide })));
  }

  adapt(fps) {
    // Dynamic resolution: below 30 fps draw fewer pixels (down to half), above 50 go back up.
    const next = fps < 30 ? Math.max(0.5, this.scale - 0.1) : fps > 50 ? Math.min(1, this.scale + 0.1) : this.scale;
    if (Math.abs(next - this.scale) > 1e-6) { this.scale = next; this.resize(this.size.width, this.size.height); }
  }

  toggleCamera() {
    this.mode = this.mode === "chase" ? "first-person" : "chase";
    this.lookYaw = null;
  }

  draw(pose, opponent) {
    if (pose) {
      this.ego.position.set(pose.x, pose.y, 0);
      this.ego.rotation.z = pose.yaw;
      this.placeCamera(pose);
    }
    this.opponent.visible = Boolean(opponent);
    if (opponent) {
      this.opponent.position.set(opponent.x, opponent.y, 0);
      this.opponent.rotation.z = opponent.yaw;
    }
    this.renderer.render(this.scene, this.camera);
  }

  placeCamera(pose) {
    // The chase camera follows the heading with a short lag (smooth, never behind a reset).
    if (this.lookYaw === null || Math.abs(wrap(pose.yaw - this.lookYaw)) > 1.5) this.lookYaw = pose.yaw;
    this.lookYaw += wrap(pose.yaw - this.lookYaw) * 0.15;
    const c = Math.cos(this.lookYaw), s = Math.sin(this.lookYaw);
    this.ego.visible = this.mode === "chase";
    if (this.mode === "chase") {
      this.camera.position.set(pose.x - 8.5 * c, pose.y - 8.5 * s, 3.2);
      this.camera.lookAt(pose.x + 12 * c, pose.y + 12 * s, 0.8);
    } else {
      const ch = Math.cos(pose.yaw), sh = Math.sin(pose.yaw);
      this.camera.position.set(pose.x + 0.2 * ch, pose.y + 0.2 * sh, 1.15);
      this.camera.lookAt(pose.x + 30 * ch, pose.y + 30 * sh, 0.6);
    }
  }
}

function car(spec) {
  const group = new THREE.Group();
  const body = new THREE.Mesh(new THREE.BoxGeometry(spec.length, spec.width, spec.height * 0.55),
    new THREE.MeshLambertMaterial({ color: spec.colour }));
  body.position.z = spec.height * 0.3;
  const cabin = new THREE.Mesh(new THREE.BoxGeometry(spec.length * 0.45, spec.width * 0.85, spec.height * 0.45),
    new THREE.MeshLambertMaterial({ color: 0x20262e }));
  cabin.position.set(-spec.length * 0.08, 0, spec.height * 0.78);
  group.add(body, cabin);
  return group;
}

export function wrap(a) {
  return Math.atan2(Math.sin(a), Math.cos(a));
}
