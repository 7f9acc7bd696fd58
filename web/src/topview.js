// The top view of a plan: look-from and look-at paths in the local frame (x east, y north,
// m) on a canvas, the look-from path coloured by the worst limit ratio per sample, the
// keyframes marked, the camera's horizontal field of view at the scrubbed time, images
// (scans), and the live vehicle with its trail.

import { ratioColour } from './feasibility.js';

export class TopView {
  constructor(canvas) {
    this.canvas = canvas;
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
    const pts = [];
    for (const s of data.samples) pts.push(s.p, s.look_at);
    for (const k of data.keyframes) pts.push(k.look_from, k.look_at);
    let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
    for (const p of pts) {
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
      if (!last || Math.hypot(p[0] - last[0], p[1] - last[1]) > 0.2) this.trail.push(p);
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
    const X = (p) => ox + (p[0] - x0) * scale;
    const Y = (p) => h - (oy + (p[1] - y0) * scale);
    this.grid(g, w, h, scale, X, Y);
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
    this.camera(g, X, Y, scale);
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
    g.fillText('N ↑  (x east, y north, m)', w - 150, 14);
  }

  /** The virtual camera at the scrubbed time: its position and horizontal field of view. */
  camera(g, X, Y, scale) {
    const s = this.data.at(this.t);
    if (!s) return;
    const half = (this.data.hfov_rad || (70 * Math.PI) / 180) / 2;
    const yaw = Math.atan2(s.look_at[1] - s.p[1], s.look_at[0] - s.p[0]);
    // To the look-at point, but no longer than a fifth of the view (far look-at points).
    const span = Math.max(this.bounds[2] - this.bounds[0], this.bounds[3] - this.bounds[1]);
    const len = Math.max(Math.min(Math.hypot(s.look_at[0] - s.p[0], s.look_at[1] - s.p[1]), span / 5), 30 / scale);
    const a = [s.p[0] + len * Math.cos(yaw - half), s.p[1] + len * Math.sin(yaw - half)];
    const b = [s.p[0] + len * Math.cos(yaw + half), s.p[1] + len * Math.sin(yaw + half)];
    g.fillStyle = 'rgba(255,255,255,0.15)';
    g.strokeStyle = '#fff';
    g.lineWidth = 1.5;
    g.beginPath();
    g.moveTo(X(s.p), Y(s.p));
    g.lineTo(X(a), Y(a));
    g.lineTo(X(b), Y(b));
    g.closePath();
    g.fill();
    g.stroke();
    g.fillStyle = '#fff';
    g.beginPath();
    g.arc(X(s.p), Y(s.p), 4, 0, 2 * Math.PI);
    g.fill();
  }
}
