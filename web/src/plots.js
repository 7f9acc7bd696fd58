// Feasibility plots of a plan (plain SVG): quantities against time with their limits as
// dashed lines (class `limit`), the report's violation intervals shaded (class
// `violation`) and samples beyond a limit drawn red; and the progress curves of a
// retimed shot with their durations.

const NS = 'http://www.w3.org/2000/svg';
const W = 640;
const H = 200;
const M = { l: 48, r: 10, t: 22, b: 26 };
const COLOURS = ['#4fc3f7', '#ffb74d', '#aed581', '#f06292', '#ba68c8', '#e0e0e0'];

function el(name, attrs, parent) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function niceTicks(lo, hi, n = 5) {
  const span = hi - lo || 1;
  const raw = span / n;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9; v += step) out.push(+v.toFixed(10));
  return out;
}

/**
 * One plot. `series`: [{name, t: [], y: [], colour?}]; `limits`: [{name, value, kind:
 * 'max'|'min'}]; `violations`: [{t_start, t_end, quantity}]; `markers`: vertical lines
 * [{t, name}]. Returns the <figure>.
 */
export function plot({ title, unit, series, limits = [], violations = [], markers = [], yRange }) {
  const fig = document.createElement('figure');
  fig.className = 'plot';
  fig.dataset.title = title;
  const svg = el('svg', { viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-label': title }, fig);
  let t0 = Infinity;
  let t1 = -Infinity;
  let y0 = Infinity;
  let y1 = -Infinity;
  for (const s of series) {
    for (const t of s.t) {
      t0 = Math.min(t0, t);
      t1 = Math.max(t1, t);
    }
    for (const y of s.y) {
      y0 = Math.min(y0, y);
      y1 = Math.max(y1, y);
    }
  }
  for (const m of markers) t1 = Math.max(t1, m.t);
  for (const l of limits) {
    y0 = Math.min(y0, l.value);
    y1 = Math.max(y1, l.value);
  }
  if (yRange) [y0, y1] = yRange;
  const pad = (y1 - y0 || 1) * 0.08;
  y0 -= pad;
  y1 += pad;
  const X = (t) => M.l + ((t - t0) / (t1 - t0 || 1)) * (W - M.l - M.r);
  const Y = (y) => H - M.b - ((y - y0) / (y1 - y0 || 1)) * (H - M.t - M.b);
  el('text', { x: M.l, y: 14, class: 'title' }, svg).textContent = `${title} (${unit})`;
  for (const v of niceTicks(y0, y1)) {
    el('line', { x1: M.l, x2: W - M.r, y1: Y(v), y2: Y(v), class: 'grid' }, svg);
    el('text', { x: M.l - 4, y: Y(v) + 3, class: 'tick', 'text-anchor': 'end' }, svg).textContent = v;
  }
  for (const v of niceTicks(t0, t1, 8)) {
    el('text', { x: X(v), y: H - 8, class: 'tick', 'text-anchor': 'middle' }, svg).textContent = `${v} s`;
  }
  for (const v of violations) {
    const r = el('rect', {
      x: X(v.t_start),
      y: M.t,
      width: Math.max(X(v.t_end) - X(v.t_start), 2),
      height: H - M.t - M.b,
      class: 'violation',
    }, svg);
    el('title', {}, r).textContent = `${v.quantity} broken ${v.t_start.toFixed(2)}–${v.t_end.toFixed(2)} s (worst ${v.worst.toFixed(2)} ${v.unit}, limit ${v.limit})`;
  }
  for (const l of limits) {
    const line = el('line', { x1: M.l, x2: W - M.r, y1: Y(l.value), y2: Y(l.value), class: 'limit' }, svg);
    line.dataset.limit = l.name;
    el('title', {}, line).textContent = `${l.name}: ${l.kind} ${l.value}`;
  }
  for (const m of markers) {
    el('line', { x1: X(m.t), x2: X(m.t), y1: M.t, y2: H - M.b, class: 'marker' }, svg);
    el('text', { x: X(m.t) - 3, y: M.t + 10, class: 'tick', 'text-anchor': 'end' }, svg).textContent = m.name;
  }
  const legend = document.createElement('figcaption');
  series.forEach((s, k) => {
    const colour = s.colour || COLOURS[k % COLOURS.length];
    const d = s.t.map((t, i) => `${i ? 'L' : 'M'}${X(t).toFixed(1)},${Y(s.y[i]).toFixed(1)}`).join('');
    el('path', { d, class: 'series', stroke: colour }, svg);
    // Samples beyond a limit, in red.
    const over = [];
    s.t.forEach((t, i) => {
      const y = s.y[i];
      if (limits.some((l) => (l.kind === 'max' ? y > l.value + 1e-9 : y < l.value - 1e-9) && (!l.applies || l.applies(s.name)))) {
        over.push(`M${X(t).toFixed(1)},${Y(y).toFixed(1)}h0.1`);
      }
    });
    if (over.length) el('path', { d: over.join(''), class: 'over' }, svg);
    const item = document.createElement('span');
    item.innerHTML = `<i style="background:${colour}"></i>${s.name}`;
    legend.appendChild(item);
  });
  fig.appendChild(legend);
  return fig;
}

/** Violations of the report whose quantity `match` accepts. */
function violationsOf(report, match) {
  return (report.violations || []).filter((v) => match(v.quantity));
}

function lim(report, key, name = key) {
  const l = report.limits && report.limits[key];
  return l ? [{ name, value: l.value, kind: l.kind }] : [];
}

/** The feasibility plots of a shot's report and samples. */
export function feasibilityPlots(report, samples) {
  const t = samples.map((s) => s.t);
  const figs = [];
  const rotors = samples[0].thrust_n.length;
  const thrustLimits = [];
  for (let i = 0; i < rotors; i++) {
    for (const k of ['thrust_max', 'thrust_min']) {
      const l = lim(report, `${k}[${i}]`);
      // One line per distinct value (the presets give every propeller the same limits).
      if (l.length && !thrustLimits.some((x) => x.value === l[0].value && x.kind === l[0].kind)) thrustLimits.push(...l);
    }
  }
  figs.push(plot({
    title: 'Thrust per propeller',
    unit: 'N',
    series: Array.from({ length: rotors }, (_, i) => ({ name: `propeller ${i}`, t, y: samples.map((s) => s.thrust_n[i]) })),
    limits: thrustLimits,
    violations: violationsOf(report, (q) => q.startsWith('thrust')),
  }));
  const vlim = [...lim(report, 'speed_horizontal', 'horizontal speed')];
  const climb = report.limits && report.limits.climb;
  const descent = report.limits && report.limits.descent;
  if (climb) vlim.push({ name: 'climb', value: climb.value, kind: 'max', applies: (n) => n === 'up' });
  if (descent) vlim.push({ name: 'descent', value: -descent.value, kind: 'min', applies: (n) => n === 'up' });
  vlim[0] && (vlim[0].applies = (n) => n === 'horizontal');
  figs.push(plot({
    title: 'Speed per axis',
    unit: 'm/s',
    series: [
      { name: 'east', t, y: samples.map((s) => s.v[0]) },
      { name: 'north', t, y: samples.map((s) => s.v[1]) },
      { name: 'up', t, y: samples.map((s) => s.v[2]) },
      { name: 'horizontal', t, y: samples.map((s) => Math.hypot(s.v[0], s.v[1])), colour: '#e0e0e0' },
    ],
    limits: vlim,
    violations: violationsOf(report, (q) => ['speed_horizontal', 'climb', 'descent'].includes(q)),
  }));
  figs.push(plot({
    title: 'Tilt',
    unit: 'deg',
    series: [{ name: 'tilt', t, y: samples.map((s) => s.tilt_deg) }],
    limits: lim(report, 'tilt'),
    violations: violationsOf(report, (q) => q === 'tilt'),
  }));
  figs.push(plot({
    title: 'Gimbal pitch',
    unit: 'deg',
    series: [{ name: 'gimbal pitch', t, y: samples.map((s) => s.gimbal_pitch_deg) }],
    limits: [...lim(report, 'gimbal_pitch_min'), ...lim(report, 'gimbal_pitch_max')],
    // The gimbal's range is framing: its intervals are the report's `framing`.
    violations: report.framing || [],
  }));
  return figs;
}

/**
 * The progress curves of a shot: `curves` [{name, t, s}] (arc-length fraction against
 * time, one per timing planned) and the report's retime durations as markers.
 */
export function progressPlot(retime, curves) {
  const markers = [];
  const add = (name, v) => Number.isFinite(v) && markers.push({ t: v, name: `${name} ${v.toFixed(2)} s` });
  add('designed', retime.original_duration_s);
  if (retime.duration_s !== retime.original_duration_s) add('flown', retime.duration_s);
  if (retime.stretch_duration_s !== retime.duration_s) add('stretch', retime.stretch_duration_s);
  const fig = plot({
    title: `Progress along the path (retime: ${retime.method})`,
    unit: 'fraction of the path',
    series: curves.map((c, k) => ({ name: c.name, t: c.t, y: c.s, colour: ['#e0e0e0', '#ffb74d', '#4fc3f7'][k % 3] })),
    markers,
    yRange: [0, 1],
  });
  fig.classList.add('progress');
  return fig;
}
