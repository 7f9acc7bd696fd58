// Per-sample feasibility of a plan from its report (docs/plan-report.md): the ratio of
// each quantity to its limit, the worst of them per sample (as Horus colours its paths),
// colours for ratios, and the progress along the path (arc-length fraction) against time.

/** The limit named `key` of the report, or null. */
function limit(report, key) {
  const l = report.limits && report.limits[key];
  return l && Number.isFinite(l.value) ? l.value : null;
}

/**
 * Ratio of a value to a one-sided upper limit (1 at the limit), or of its distance from
 * the middle of a two-sided range to half the range (1 at either end of the range).
 */
function ratioMax(x, max) {
  return max > 0 ? x / max : 0;
}
function ratioRange(x, lo, hi) {
  if (lo === null || hi === null || !(hi > lo)) return 0;
  return Math.abs(x - (lo + hi) / 2) / ((hi - lo) / 2);
}

/**
 * The ratio of every quantity at every sample: `{ quantity: Float64Array }` and `worst`,
 * the largest ratio per sample. Quantities: `speed_horizontal`, `climb`, `descent`,
 * `tilt`, `thrust[i]` (both thrust limits of propeller i), `gimbal_pitch` (its range).
 */
export function ratios(report, samples) {
  const n = samples.length;
  const out = {};
  const add = (name, f) => {
    const a = new Float64Array(n);
    for (let i = 0; i < n; i++) a[i] = f(samples[i]);
    out[name] = a;
  };
  const sh = limit(report, 'speed_horizontal');
  const climb = limit(report, 'climb');
  const descent = limit(report, 'descent');
  const tilt = limit(report, 'tilt');
  if (sh !== null) add('speed_horizontal', (s) => ratioMax(Math.hypot(s.v[0], s.v[1]), sh));
  if (climb !== null) add('climb', (s) => ratioMax(Math.max(s.v[2], 0), climb));
  if (descent !== null) add('descent', (s) => ratioMax(Math.max(-s.v[2], 0), descent));
  if (tilt !== null) add('tilt', (s) => ratioMax(s.tilt_deg, tilt));
  const rotors = n ? samples[0].thrust_n.length : 0;
  for (let i = 0; i < rotors; i++) {
    const lo = limit(report, `thrust_min[${i}]`);
    const hi = limit(report, `thrust_max[${i}]`);
    add(`thrust[${i}]`, (s) => ratioRange(s.thrust_n[i], lo, hi));
  }
  const glo = limit(report, 'gimbal_pitch_min');
  const ghi = limit(report, 'gimbal_pitch_max');
  add('gimbal_pitch', (s) => ratioRange(s.gimbal_pitch_deg, glo, ghi));
  const worst = new Float64Array(n);
  for (const a of Object.values(out)) for (let i = 0; i < n; i++) worst[i] = Math.max(worst[i], a[i]);
  return { by: out, worst };
}

/** Hue (degrees) of a ratio in [0, 1]: green (0) through yellow (0.75) to red (1). */
function ratioHue(r) {
  const t = Math.min(Math.max(r, 0), 1);
  return t < 0.75 ? 120 - (60 * t) / 0.75 : 60 - (60 * (t - 0.75)) / 0.25;
}

/** CSS colour of a ratio: green (0) through yellow (0.75) to red (1), magenta beyond. */
export function ratioColour(r) {
  if (!(r >= 0)) return '#888';
  if (r > 1) return '#e0f';
  return `hsl(${ratioHue(r).toFixed(0)}, 85%, 45%)`;
}

/** RGB (0–1) of a ratio, as ratioColour, for WebGL vertex colours. */
export function ratioRgb(r) {
  if (!(r >= 0)) return [0.53, 0.53, 0.53];
  if (r > 1) return [0.88, 0, 1];
  const h = ratioHue(r) / 360;
  const s = 0.85;
  const l = 0.45;
  const q = l < 0.5 ? l * (1 + s) : l + s - l * s;
  const p = 2 * l - q;
  const f = (t) => {
    t = (t + 1) % 1;
    if (t < 1 / 6) return p + (q - p) * 6 * t;
    if (t < 1 / 2) return q;
    if (t < 2 / 3) return p + (q - p) * (2 / 3 - t) * 6;
    return p;
  };
  return [f(h + 1 / 3), f(h), f(h - 1 / 3)];
}

/** Progress along the path against time: `{t, s}` with s the arc-length fraction (0–1). */
export function progressCurve(samples) {
  const t = samples.map((x) => x.t);
  const s = new Float64Array(samples.length);
  for (let i = 1; i < samples.length; i++) {
    const a = samples[i - 1].p;
    const b = samples[i].p;
    s[i] = s[i - 1] + Math.hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
  }
  const total = s[s.length - 1] || 1;
  return { t, s: Array.from(s, (x) => x / total) };
}

/** Samples of a flight path file (GET /plans/{id}/path) in the report's sample shape. */
export function pathSamples(path) {
  const c = Object.fromEntries(path.columns.map((name, i) => [name, i]));
  return path.samples.map((r) => ({
    t: r[c.t],
    p: [r[c.px], r[c.py], r[c.pz]],
    v: [r[c.vx], r[c.vy], r[c.vz]],
    look_at: [r[c.look_at_x], r[c.look_at_y], r[c.look_at_z]],
    yaw_rad: r[c.yaw_rad],
    gimbal_pitch_deg: (r[c.gimbal_pitch_rad] * 180) / Math.PI,
  }));
}

/** The sample at time t (linear between neighbours), with `i` the index before it. */
export function sampleAt(samples, t) {
  const n = samples.length;
  if (!n) return null;
  if (t <= samples[0].t) return { ...samples[0], i: 0 };
  if (t >= samples[n - 1].t) return { ...samples[n - 1], i: n - 1 };
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (samples[mid].t <= t) lo = mid;
    else hi = mid;
  }
  const a = samples[lo];
  const b = samples[hi];
  const u = (t - a.t) / (b.t - a.t || 1);
  const mix = (x, y) => x.map((v, k) => v + u * (y[k] - v));
  return {
    t,
    i: lo,
    p: mix(a.p, b.p),
    look_at: mix(a.look_at, b.look_at),
    yaw_rad: a.yaw_rad,
    gimbal_pitch_deg: a.gimbal_pitch_deg + u * (b.gimbal_pitch_deg - a.gimbal_pitch_deg),
  };
}
