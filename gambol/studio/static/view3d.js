// The studio's 3D view: the live character drawn on a 2D canvas with our own perspective projection
// (docs/studio.md: no 3D library to install or vendor; capsules, spheres and boxes are all the models use).
// Geoms come once with the hello (in their body's frame); each frame brings body positions and quaternions.
"use strict";

const V3 = {
  add: (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]],
  sub: (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]],
  mul: (a, s) => [a[0] * s, a[1] * s, a[2] * s],
  dot: (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2],
  cross: (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]],
  norm: (a) => { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; },
};

// rotate v by unit quaternion q = (w, x, y, z)
function qrot(q, v) {
  const [w, x, y, z] = q;
  const tx = 2 * (y * v[2] - z * v[1]), ty = 2 * (z * v[0] - x * v[2]), tz = 2 * (x * v[1] - y * v[0]);
  return [v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)];
}
function qmul(a, b) {
  return [a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3], a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1], a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]];
}

const LAYER_COLORS = { hold: "#888", keyframe: "#4c9be8", script: "#b070e0", reactive: "#e8a23c", interactive: "#5fd36a" };

class View3D {
  constructor(canvas) {
    this.c = canvas; this.g = canvas.getContext("2d");
    this.az = 180; this.el = 12; this.dist = 3.4; this.target = [0, 0, 0.9]; this.follow = true;
    this.geoms = []; this.bodyIndex = {}; this.frame = null;
    this.show = { support: true, contacts: true, layers: true };
    this.effectors = {};        // name -> body of its link
    this.selectedEffector = null; this.ikTarget = null;   // live-frame position of the dragged target
    this.jointBodies = {};      // joint -> body it moves (for the per-joint layer dots)
    this.frames = 0; this.fps = 0; this._fpsT = performance.now(); this._fpsN = 0;
    this.onPickEffector = null; this.onDragTarget = null; this.onDragEnd = null;
    this._drag = null;
    this._bind();
  }
  setModel(hello) {
    this.geoms = hello.geoms;
    this.effectors = hello.effector_links || {};
    this.jointBodies = hello.joint_bodies || {};
    this.characterBodies = new Set(hello.character_bodies);
    this.root = hello.root;
  }
  setFrame(f) {
    if (f.bodies) { this.bodyIndex = {}; f.bodies.forEach((b, i) => { this.bodyIndex[b] = i; }); }
    if (f.joint_names) this.jointNames = f.joint_names;
    this.frame = f;
  }
  bodyPos(name) {
    const i = this.bodyIndex[name]; const f = this.frame;
    if (i === undefined || !f) return null;
    return [f.pos[3 * i], f.pos[3 * i + 1], f.pos[3 * i + 2]];
  }
  bodyQuat(name) {
    const i = this.bodyIndex[name]; const f = this.frame;
    return [f.quat[4 * i], f.quat[4 * i + 1], f.quat[4 * i + 2], f.quat[4 * i + 3]];
  }
  preset(name) {
    const yaw = this._rootYaw();
    const cams = { front: [0, 10, 3.4], side: [-90, 10, 3.4], iso: [-45, 22, 3.8] };
    const [a, e, d] = cams[name] || cams.front;
    this.az = yaw + a; this.el = e; this.dist = d;
  }
  _rootYaw() {
    if (!this.frame || this.bodyIndex[this.root] === undefined) return 0;
    const fwd = qrot(this.bodyQuat(this.root), [1, 0, 0]);
    return Math.atan2(fwd[1], fwd[0]) * 180 / Math.PI;
  }
  // camera basis: eye, right, up, forward
  camera() {
    if (this.follow && this.frame) {
      const r = this.bodyPos(this.root);
      if (r) this.target = [r[0], r[1], 0.9];
    }
    const a = this.az * Math.PI / 180, e = this.el * Math.PI / 180;
    const dir = [Math.cos(e) * Math.cos(a), Math.cos(e) * Math.sin(a), Math.sin(e)];
    const eye = V3.add(this.target, V3.mul(dir, this.dist));
    const f = V3.norm(V3.sub(this.target, eye));
    const r = V3.norm(V3.cross(f, [0, 0, 1]));
    const u = V3.cross(r, f);
    return { eye, f, r, u, fpx: 0.9 * this.c.height };
  }
  project(p, cam) {
    const d = V3.sub(p, cam.eye);
    const z = V3.dot(d, cam.f);
    if (z < 0.05) return null;
    return [this.c.width / 2 + cam.fpx * V3.dot(d, cam.r) / z, this.c.height / 2 - cam.fpx * V3.dot(d, cam.u) / z, z];
  }
  screenOf(p) { const q = this.project(p, this.camera()); return q ? { x: q[0], y: q[1] } : null; }

  draw() {
    const g = this.g, W = this.c.width, H = this.c.height;
    g.fillStyle = "#2b3038"; g.fillRect(0, 0, W, H);
    const cam = this.camera(); this._cam = cam;
    this._grid(cam);
    const f = this.frame;
    if (f && this.show.support) this._support(cam);
    if (f) this._geoms(cam);
    if (f && this.show.support && f.com && f.com.length === 3) this._com(cam);
    if (f && this.show.contacts) this._contacts(cam);
    if (f && this.show.layers) this._layers(cam);
    if (f) this._effectorRings(cam);
    this._fpsN++; this.frames++;
    const now = performance.now();
    if (now - this._fpsT >= 1000) { this.fps = this._fpsN * 1000 / (now - this._fpsT); this._fpsN = 0; this._fpsT = now; }
  }
  _grid(cam) {
    const g = this.g; g.strokeStyle = "#3c434e"; g.lineWidth = 1;
    const cx = Math.round(this.target[0]), cy = Math.round(this.target[1]);
    for (let i = -5; i <= 5; i++) {
      for (const [a, b] of [[[cx + i, cy - 5, 0], [cx + i, cy + 5, 0]], [[cx - 5, cy + i, 0], [cx + 5, cy + i, 0]]]) {
        const p = this.project(a, cam), q = this.project(b, cam);
        if (p && q) { g.beginPath(); g.moveTo(p[0], p[1]); g.lineTo(q[0], q[1]); g.stroke(); }
      }
    }
  }
  _geoms(cam) {
    const items = [];
    for (const geo of this.geoms) {
      if (this.bodyIndex[geo.body] === undefined) continue;
      const bp = this.bodyPos(geo.body), bq = this.bodyQuat(geo.body);
      const c = V3.add(bp, qrot(bq, geo.pos)), q = qmul(bq, geo.quat);
      if (geo.kind === "capsule") {
        const h = geo.size[1], r = geo.size[0];
        const a = V3.add(c, qrot(q, [0, 0, h])), b = V3.add(c, qrot(q, [0, 0, -h]));
        const pa = this.project(a, cam), pb = this.project(b, cam);
        if (pa && pb) items.push({ z: (pa[2] + pb[2]) / 2, kind: "cap", pa, pb, r, geo });
      } else if (geo.kind === "sphere") {
        const p = this.project(c, cam);
        if (p) items.push({ z: p[2], kind: "sph", p, r: geo.size[0], geo });
      } else if (geo.kind === "box") {
        const pts = [];
        for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) {
          const p = this.project(V3.add(c, qrot(q, [sx * geo.size[0], sy * geo.size[1], sz * geo.size[2]])), cam);
          if (p) pts.push(p);
        }
        if (pts.length === 8) items.push({ z: pts.reduce((s, p) => s + p[2], 0) / 8, kind: "box", pts, geo });
      }
    }
    items.sort((a, b) => b.z - a.z);
    const g = this.g;
    for (const it of items) {
      const [r0, g0, b0] = it.geo.rgba;
      const shade = Math.max(0.45, Math.min(1.0, 1.25 - 0.12 * it.z));
      const col = `rgb(${Math.round(255 * r0 * shade)},${Math.round(255 * g0 * shade)},${Math.round(255 * b0 * shade)})`;
      if (it.kind === "cap") {
        g.strokeStyle = col; g.lineCap = "round"; g.lineWidth = Math.max(1, 2 * it.r * this._cam.fpx / it.z);
        g.beginPath(); g.moveTo(it.pa[0], it.pa[1]); g.lineTo(it.pb[0], it.pb[1]); g.stroke();
      } else if (it.kind === "sph") {
        g.fillStyle = col; g.beginPath(); g.arc(it.p[0], it.p[1], Math.max(1, it.r * this._cam.fpx / it.z), 0, 2 * Math.PI); g.fill();
      } else {
        const hull = convexHull2(it.pts.map((p) => [p[0], p[1]]));
        g.fillStyle = col; g.beginPath(); hull.forEach((p, i) => (i ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1]))); g.closePath(); g.fill();
      }
    }
  }
  _support(cam) {
    const s = this.frame.support; if (!s || s.length < 4) return;
    const g = this.g; g.beginPath();
    for (let i = 0; i < s.length; i += 2) {
      const p = this.project([s[i], s[i + 1], 0.002], cam); if (!p) return;
      i ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1]);
    }
    g.closePath(); g.fillStyle = "rgba(80,200,120,0.25)"; g.fill(); g.strokeStyle = "#5c8"; g.lineWidth = 1.5; g.stroke();
  }
  _com(cam) {
    const c = this.frame.com, g = this.g;
    const p = this.project(c, cam), q = this.project([c[0], c[1], 0], cam);
    if (!p || !q) return;
    g.strokeStyle = "#fd4"; g.setLineDash([4, 3]); g.lineWidth = 1; g.beginPath(); g.moveTo(p[0], p[1]); g.lineTo(q[0], q[1]); g.stroke(); g.setLineDash([]);
    g.fillStyle = "#fd4"; g.beginPath(); g.arc(p[0], p[1], 5, 0, 2 * Math.PI); g.fill();
    g.beginPath(); g.arc(q[0], q[1], 4, 0, 2 * Math.PI); g.fill();
  }
  _contacts(cam) {
    const g = this.g;
    for (const c of this.frame.contacts || []) {
      if (!c.pos || c.pos.length < 3) continue;
      const p = this.project(c.pos, cam); if (!p) continue;
      g.fillStyle = "#f45"; g.beginPath(); g.arc(p[0], p[1], 2 + Math.min(6, Math.sqrt(c.force) / 4), 0, 2 * Math.PI); g.fill();
    }
  }
  _layers(cam) {
    const f = this.frame; if (!f.owner || !this.jointNames) return;
    const g = this.g;
    const seen = {};
    this.jointNames.forEach((j, i) => {
      const body = this.jointBodies[j]; if (!body) return;
      const p0 = this.bodyPos(body); if (!p0) return;
      const k = seen[body] = (seen[body] || 0) + 1;
      const p = this.project(p0, cam); if (!p) return;
      const own = f.owner[i], layer = own >= 0 ? f.layers[own] : "hold";
      g.fillStyle = LAYER_COLORS[layer] || "#fff";
      g.beginPath(); g.arc(p[0] + 7 * (k - 1), p[1] - 9, 3.2, 0, 2 * Math.PI); g.fill();
    });
  }
  _effectorRings(cam) {
    const g = this.g;
    for (const [name, body] of Object.entries(this.effectors)) {
      const p0 = this.bodyPos(body); if (!p0) continue;
      const p = this.project(p0, cam); if (!p) continue;
      const sel = name === this.selectedEffector;
      g.strokeStyle = sel ? "#6cf" : "rgba(220,230,255,0.7)"; g.lineWidth = sel ? 2.5 : 1.5;
      g.beginPath(); g.arc(p[0], p[1], 11, 0, 2 * Math.PI); g.stroke();
    }
    if (this.selectedEffector && this.ikTarget) {
      const p = this.project(this.ikTarget, cam);
      if (p) { g.fillStyle = "rgba(100,200,255,0.85)"; g.beginPath(); g.arc(p[0], p[1], 8, 0, 2 * Math.PI); g.fill();
        g.strokeStyle = "#fff"; g.lineWidth = 1; g.stroke(); }
    }
  }
  // ---- mouse: click a ring to pick an effector, drag its target; drag elsewhere orbits; wheel zooms ----
  _pos(ev) { const b = this.c.getBoundingClientRect(); return [(ev.clientX - b.left) * this.c.width / b.width, (ev.clientY - b.top) * this.c.height / b.height]; }
  _bind() {
    const c = this.c;
    c.addEventListener("mousedown", (ev) => {
      const [x, y] = this._pos(ev); const cam = this.camera();
      if (this.selectedEffector && this.ikTarget) {
        const p = this.project(this.ikTarget, cam);
        if (p && Math.hypot(p[0] - x, p[1] - y) < 14) { this._drag = { kind: "target", x, y, start: this.ikTarget.slice(), depth: p[2] }; return; }
      }
      for (const [name, body] of Object.entries(this.effectors)) {
        const p0 = this.bodyPos(body); const p = p0 && this.project(p0, cam);
        if (p && Math.hypot(p[0] - x, p[1] - y) < 14) {
          this.selectedEffector = name; this.ikTarget = p0.slice();
          if (this.onPickEffector) this.onPickEffector(name, p0);
          this._drag = { kind: "target", x, y, start: p0.slice(), depth: p[2] };
          return;
        }
      }
      this._drag = { kind: "orbit", x, y, az: this.az, el: this.el };
      c.style.cursor = "grabbing";
    });
    window.addEventListener("mousemove", (ev) => {
      const d = this._drag; if (!d) return;
      const [x, y] = this._pos(ev);
      if (d.kind === "orbit") {
        this.az = d.az - (x - d.x) * 0.4; this.el = Math.max(-80, Math.min(85, d.el + (y - d.y) * 0.3));
      } else {
        const cam = this._cam || this.camera(); const s = d.depth / cam.fpx;
        this.ikTarget = V3.add(d.start, V3.add(V3.mul(cam.r, (x - d.x) * s), V3.mul(cam.u, -(y - d.y) * s)));
        if (this.onDragTarget) this.onDragTarget(this.selectedEffector, this.ikTarget, false);
      }
    });
    window.addEventListener("mouseup", () => {
      const d = this._drag; this._drag = null; c.style.cursor = "grab";
      if (d && d.kind === "target" && this.onDragTarget) this.onDragTarget(this.selectedEffector, this.ikTarget, true);
    });
    c.addEventListener("wheel", (ev) => { ev.preventDefault(); this.dist = Math.max(0.8, Math.min(15, this.dist * Math.exp(ev.deltaY * 0.001))); }, { passive: false });
  }
}

function convexHull2(pts) {
  pts = pts.slice().sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lo = [], hi = [];
  for (const p of pts) { while (lo.length >= 2 && cross(lo[lo.length - 2], lo[lo.length - 1], p) <= 0) lo.pop(); lo.push(p); }
  for (const p of pts.slice().reverse()) { while (hi.length >= 2 && cross(hi[hi.length - 2], hi[hi.length - 1], p) <= 0) hi.pop(); hi.push(p); }
  return lo.slice(0, -1).concat(hi.slice(0, -1));
}

window.View3D = View3D; window.LAYER_COLORS = LAYER_COLORS;
