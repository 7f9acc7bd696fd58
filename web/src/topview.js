// The top view (x east, y north, m) and the side view (along the look-from path's main
// horizontal direction against height, m) of a plan in its local frame, on a canvas: the look-from path coloured by the worst limit ratio per sample, the
// keyframes marked, the camera's horizontal field of view at the scrubbed time, images
// (scans), and the live vehicle with its trail.

import { ratioColour } from './feasibility.js';

/** The horizontal unit direction along which a path spreads most (principal axis), [e, n]. */
function mainDirection(points) {
  const n = points.length || 1;
  const mx = points.reduce((a, p) => a + p[0], 0) / n;
  const my = points.reduce((a, p) => a + p[1], 0) / n;
  let [sxx, syy, sxy] = [0, 0, 0];
  for (const p of points) {
    sxx += (p[0] - mx) ** 2;
    syy += (p[1] - my) ** 2;
    sxy += (p[0] - mx) * (p[1] - my);
  }
  if (sxx + syy < 1e-6) return [1, 0];
  const angle = 0.5 * Math.atan2(2 * sxy, sxx - syy);
  return [Math.cos(angle), Math.sin(angle)];
}

export class TopView {
  /** `mode`: `top` (east, north) or `side` (along the path's main direction, up). */
  constructor(canvas, mode = 'top') {
    this.canvas = canvas;
    this.mode = mode;
    this.proj = (p) => [p[0], p[1]];
    this.data = null;
    this.t = 0;
    this.vehicle = null;
    this.trail = [];
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** `data`: {samples, worst (per sample or null), keyframes, images, hfov_rad}. */
  set(data) {
    this.data = data;
    this.trail = [];
    this.vehicle = null;
    if (this.mode === 'side') {
      const d = mainDirection(data.samples.map((x) => x.p));
      this.direction = d;
      this.proj = (p) => [p[0] * d[0] + p[1] * d[1], p[2]];
    }
    const pts = [];
    for (const s of data.samples) pts.push(s.p, s.look_at);
    for (const k of data.keyframes) pts.push(k.look_from, k.look_at);
    let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
    for (const q of pts) {
      const p = this.proj(q);
      x0 = Math.min(x0, p[0]);
      x1 = Math.max(x1, p[0]);
      y0 = Math.min(y0, p[1]);
      y1 = Math.max(y1, p[1]);
    }
    const pad = Math.max(x1 - x0, y1 - y0, 10) * 0.08;
    this.bounds = [x0 - pad, y0 - pad, x1 + pad, y1 + pad];
    this.draw();
  }

  setTime(t) {
    this.t = t;
    this.draw();
  }

  /** The vehicle's position in the plan's frame (m) or null. */
  setVehicle(p) {
    this.vehicle = p;
    if (p) {
      const last = this.trail[this.trail.length - 1];
      if (!last || Math.hypot(p[0] - last[0], p[1] - last[1], p[2] - last[2]) > 0.2) this.trail.push(p);
      if (this.trail.length > 2000) this.trail.shift();
    }
    this.draw();
  }

  draw() {
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth;
    const h = c.clientHeight;
    if (!w || !h) return;
    c.width = Math.round(w * dpr);
    c.height = Math.round(h * dpr);
    const g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.fillStyle = '#10161d';
    g.fillRect(0, 0, w, h);
    if (!this.data) return;
    const [x0, y0, x1, y1] = this.bounds;
    const scale = Math.min(w / (x1 - x0), h / (y1 - y0));
    const ox = (w - scale * (x1 - x0)) / 2;
    const oy = (h - scale * (y1 - y0)) / 2;
    const gx = (p) => ox + (p[0] - x0) * scale;
    const gy = (p) => h - (oy + (p[1] - y0) * scale);
    this.grid(g, w, h, scale, gx, gy);
    const X = (p) => gx(this.proj(p));
    const Y = (p) => gy(this.proj(p));
    const { samples, worst, keyframes, images } = this.data;
    // Look-at path: thin, dashed.
    g.setLineDash([4, 3]);
    g.lineWidth = 1.5;
    g.strokeStyle = '#5aa9ff';
    g.beginPath();
    samples.forEach((s, i) => (i ? g.lineTo(X(s.look_at), Y(s.look_at)) : g.moveTo(X(s.look_at), Y(s.look_at))));
    g.stroke();
    g.setLineDash([]);
    // Look-from path, coloured per segment by the worst ratio.
    g.lineWidth = 3;
    for (let i = 1; i < samples.length; i++) {
      g.strokeStyle = worst ? ratioColour(Math.max(worst[i - 1], worst[i])) : '#ddd';
      g.beginPath();
      g.moveTo(X(samples[i - 1].p), Y(samples[i - 1].p));
      g.lineTo(X(samples[i].p), Y(samples[i].p));
      g.stroke();
    }
    // Keyframes: squares on the look-from path, crosses at the look-at points.
    g.lineWidth = 2;
    keyframes.forEach((k, i) => {
      g.strokeStyle = '#fff';
      g.strokeRect(X(k.look_from) - 5, Y(k.look_from) - 5, 10, 10);
      g.fillStyle = '#fff';
      g.font = '11px sans-serif';
      g.fillText(`K${i}`, X(k.look_from) + 7, Y(k.look_from) - 7);
      g.strokeStyle = '#5aa9ff';
      g.beginPath();
      g.moveTo(X(k.look_at) - 5, Y(k.look_at) - 5);
      g.lineTo(X(k.look_at) + 5, Y(k.look_at) + 5);
      g.moveTo(X(k.look_at) + 5, Y(k.look_at) - 5);
      g.lineTo(X(k.look_at) - 5, Y(k.look_at) + 5);
      g.stroke();
    });
    g.fillStyle = '#ffd24a';
    for (const { p } of images) g.fillRect(X(p) - 2, Y(p) - 2, 4, 4);
    this.camera(g, gx, gy, scale);
    // The vehicle: its trail and where it is now.
    if (this.trail.length > 1) {
      g.strokeStyle = '#ff5ad2';
      g.lineWidth = 1.5;
      g.beginPath();
      this.trail.forEach((p, i) => (i ? g.lineTo(X(p), Y(p)) : g.moveTo(X(p), Y(p))));
      g.stroke();
    }
    if (this.vehicle) {
      const v = this.vehicle;
      g.fillStyle = '#ff5ad2';
      g.strokeStyle = '#fff';
      g.beginPath();
      g.arc(X(v), Y(v), 7, 0, 2 * Math.PI);
      g.fill();
      g.stroke();
      g.fillStyle = '#fff';
      g.font = 'bold 12px sans-serif';
      g.fillText(`vehicle ${v[2].toFixed(1)} m`, X(v) + 10, Y(v) + 4);
    }
  }

  grid(g, w, h, scale, X, Y) {
    const [x0, y0, x1, y1] = this.bounds;
    const step = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000].find((s) => s * scale > 60) || 2000;
    g.strokeStyle = '#1f2a35';
    g.fillStyle = '#56677a';
    g.font = '10px sans-serif';
    g.lineWidth = 1;
    for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
      g.beginPath();
      g.moveTo(X([x, 0]), 0);
      g.lineTo(X([x, 0]), h);
      g.stroke();
      g.fillText(`${x} m`, X([x, 0]) + 2, h - 4);
    }
    for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
      g.beginPath();
      g.moveTo(0, Y([0, y]));
      g.lineTo(w, Y([0, y]));
      g.stroke();
      g.fillText(`${y} m`, 2, Y([0, y]) - 2);
    }
    if (this.mode === 'top') g.fillText('N ↑  (x east, y north, m)', w - 150, 14);
    else {
      const deg = ((90 - (Math.atan2(this.direction[1], this.direction[0]) * 180) / Math.PI) + 360) % 360;
      g.fillText(`side: along heading ${deg.toFixed(0)}° → , up ↑ (m)`, w - 210, 14);
    }
  }

  /** The virtual camera at the scrubbed time: its position and horizontal field of view. */
  camera(g, gx, gy, scale) {
    const s = this.data.at(this.t);
    if (!s) return;
    // The field of view in the view's plane: horizontal in the top view, vertical in the side.
    const half = (this.mode === 'top' ? this.data.hfov_rad || (60 * Math.PI) / 180 : this.data.vfov_rad || (40 * Math.PI) / 180) / 2;
    const p = this.proj(s.p);
    const q = this.proj(s.look_at);
    const yaw = Math.atan2(q[1] - p[1], q[0] - p[0]);
    // To the look-at point, but no longer than a fifth of the view (far look-at points).
    const span = Math.max(this.bounds[2] - this.bounds[0], this.bounds[3] - this.bounds[1]);
    const len = Math.max(Math.min(Math.hypot(q[0] - p[0], q[1] - p[1]), span / 5), 30 / scale);
    const a = [p[0] + len * Math.cos(yaw - half), p[1] + len * Math.sin(yaw - half)];
    const b = [p[0] + len * Math.cos(yaw + half), p[1] + len * Math.sin(yaw + half)];
    g.fillStyle = 'rgba(255,255,255,0.15)';
    g.strokeStyle = '#fff';
    g.lineWidth = 1.5;
    g.beginPath();
    g.moveTo(gx(p), gy(p));
    g.lineTo(gx(a), gy(a));
    g.lineTo(gx(b), gy(b));
    g.closePath();
    g.fill();
    g.stroke();
    g.fillStyle = '#fff';
    g.beginPath();
    g.arc(gx(p), gy(p), 4, 0, 2 * Math.PI);
    g.fill();
  }
}
