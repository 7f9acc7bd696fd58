// The operator page: login (the API token, kept in sessionStorage), missions, the plan's
// preview and feasibility plots, the flight and the exports. Everything comes from the
// daemon's API (docs/api.md); nothing is loaded from elsewhere.

import './style.css';
import { api, token, setToken, whenUnauthorized, followEvents } from './api.js';
import { $, showError, clearError, fmt } from './ui.js';
import { ratios, pathSamples, progressCurve, sampleAt } from './feasibility.js';
import { TopView } from './topview.js';
import { View3D } from './view3d.js';
import { feasibilityPlots, progressPlot } from './plots.js';
import { Missions } from './missions.js';
import { Flight } from './flight.js';

const top = new TopView($('top'));
const side = new TopView($('side'), 'side');
const flat = [top, side];
const view3d = new View3D($('three'));
let current = null; // {planId, report, samples, mission}
let stopEvents = null;

const flight = new Flight({
  onVehicle: (p) => {
    for (const v of flat) v.setVehicle(p);
    view3d.setVehicle(p);
  },
});

const missions = new Missions({
  onSelect: (m) => {
    if (!m) for (const id of ['plan-panel', 'preview-panel', 'plots-panel', 'exports-panel']) $(id).hidden = true;
  },
  onOpenPlan: (planId, m) => openPlan(planId, m),
});

// ---- Login ----

function askToken(message) {
  if (stopEvents) stopEvents();
  stopEvents = null;
  $('login').hidden = false;
  if (message) showError('login-error', { message });
  $('token').focus();
}

whenUnauthorized(() => {
  setToken(null);
  askToken('The daemon refused the token: type it again.');
});

$('login-form').addEventListener('submit', async (e) => {
  e.preventDefault();
  clearError('login-error');
  setToken($('token').value.trim());
  try {
    await start();
  } catch (err) {
    if (err.status !== 401) showError('login-error', err);
  }
});

$('logout').addEventListener('click', () => {
  setToken(null);
  location.reload();
});

async function start() {
  const status = await api('GET', '/status');
  $('login').hidden = true;
  $('token').value = '';
  showLink(status.link);
  await missions.refresh();
  await flight.load();
  stopEvents = followEvents(
    {
      job: (j) => missions.jobEvent(j),
      flight: (f) => flight.update(f),
      status: (s) => showLink(s.link),
      lagged: () => flight.load(),
    },
    (on) => {
      $('events-state').textContent = `events: ${on ? 'on' : 'reconnecting'}`;
      $('events-state').dataset.on = String(on);
    },
  );
}

function showLink(link) {
  const el = $('link-state');
  const st = link.state;
  el.textContent = `link: ${link.alive ? (st ? st.link_status : 'alive') : 'not alive'}${st ? ` · GPS fix ${st.gps_fix_type} · battery ${st.battery_remaining_pct >= 0 ? `${st.battery_remaining_pct.toFixed(0)} %` : '?'}` : ''}`;
  el.dataset.ok = String(!!(link.alive && st && st.link_status === 'connected'));
}

// ---- A plan: summary, preview, plots, exports ----

async function openPlan(planId, mission) {
  const report = await api('GET', `/plans/${planId}`);
  let samples = null;
  let worst = null;
  if (report.kind === 'shot') {
    try {
      samples = (await api('GET', `/plans/${planId}/samples`)).samples;
      worst = ratios(report, samples).worst;
    } catch (e) {
      if (e.code !== 'no-samples') throw e;
    }
  }
  let path = null;
  try {
    path = await api('GET', `/plans/${planId}/path`);
  } catch (e) {
    if (e.status !== 404) throw e;
  }
  current = { planId, report, samples, mission, path };
  summary(report, !!samples, !!path);
  const along = path ? pathSamples(path) : [];
  const shown = samples || along;
  // The planned image poses: the camera at each trigger time of the path (scans).
  const images = path ? path.triggers_s.map((t) => sampleAt(along, t)) : [];
  const coverage = coverageOf(report);
  const data = {
    samples: shown,
    worst,
    keyframes: mission.keyframes || [],
    images,
    coverage,
    at: (t) => sampleAt(shown, t),
  };
  document.body.dataset.heatmap = coverage ? String(coverage.samples.length) : '';
  $('preview-panel').hidden = !shown.length;
  const note = $('scan-note');
  note.hidden = report.kind !== 'scan';
  if (report.kind === 'scan') {
    const heat = coverage
      ? ` The coverage heat map (3-D view): a point per surface sample, dark blue uncovered through green to yellow, every direction of its hemisphere seen (${coverage.samples.length} samples, ${fmt(coverage.of_images, 0)} of ${fmt(coverage.total_sr, 0)} sr covered by the images as flown).`
      : '';
    note.textContent = path
      ? `Scan: the flight path (uncoloured: a scan's report has no per-sample limits) and its ${images.length} images (yellow: the camera's planned pose at each trigger time, a frustum each in the 3-D view), from GET /plans/${planId}/path. The scene mesh (grey, 3-D view) is the stored scene.${heat}`
      : `Scan: this plan has no flight path (no flyable trajectory), so there is no path to draw.${heat}`;
  }
  if (shown.length) {
    for (const v of flat) v.set(data);
    view3d.set(data);
    const end = shown[shown.length - 1].t;
    $('time').max = String(end);
    setTime(0);
  }
  plots(report, samples);
  loadSceneMesh(planId).catch((e) => showError('plan-error', e, 'scene mesh: '));
  $('exports-panel').hidden = false;
  const why = {
    kml: path ? '' : 'this plan has no flight path',
    geojson: path ? '' : 'this plan has no flight path',
    csv: samples ? '' : report.kind === 'scan' ? "a scan's report has no samples" : 'this plan was made without samples',
    'odm-geo.txt': images.length ? '' : 'this plan takes no images (scans do)',
    'colmap-images.txt': images.length ? '' : 'this plan takes no images (scans do)',
  };
  for (const b of document.querySelectorAll('[data-export]')) {
    b.disabled = !!why[b.dataset.export];
    b.title = why[b.dataset.export];
  }
  flight.setPlan(path ? planId : null, report.feasible, report.framing || []);
  document.body.dataset.plan = planId;
}

/**
 * A scan report's coverage heat map (docs/plan-report.md: `plan.surface_samples`, each
 * sample's coverage by the flown images, sr, out of `coverage_model.sample_max_sr`), or
 * null for a shot or a report without it.
 */
function coverageOf(report) {
  const plan = report.kind === 'scan' && report.report && report.report.plan;
  const samples = plan && plan.surface_samples;
  const max = plan && plan.coverage_model && plan.coverage_model.sample_max_sr;
  if (!Array.isArray(samples) || !samples.length || !(max > 0)) return null;
  return { samples, max_sr: max, of_images: plan.coverage_of_images, total_sr: max * samples.length };
}

/** The scene mesh of a scan's plan (its `scene_id`) into the 3-D view, else none. */
async function loadSceneMesh(planId) {
  const { plans } = await api('GET', '/plans');
  const meta = plans.find((p) => p.id === planId);
  const sceneId = meta && meta.details.scene_id;
  if (!sceneId) {
    view3d.setSceneMesh(null, null);
    return;
  }
  const scene = await api('GET', `/scenes/${sceneId}`);
  const r = await api('GET', `/scenes/${sceneId}/data`, undefined, { raw: true });
  const bytes = await r.arrayBuffer();
  if (current && current.planId === planId) view3d.setSceneMesh(scene.format, bytes);
  document.body.dataset.sceneMesh = scene.name;
}

function summary(report, hasSamples, hasPath) {
  const box = $('summary');
  box.textContent = '';
  const h = document.createElement('p');
  const framingWarning = report.verdict === 'flyable_with_framing_warning';
  h.className = `verdict ${framingWarning ? 'warn' : report.feasible ? 'ok' : 'bad'}`;
  h.id = 'verdict';
  if (report.kind === 'shot') {
    const r = report.retime;
    const verdict = framingWarning ? 'FLYABLE WITH A FRAMING WARNING' : report.feasible ? 'FEASIBLE' : 'INFEASIBLE';
    h.textContent = `${report.name} on ${report.vehicle}: ${verdict}, ${fmt(report.duration_s)} s`;
    box.appendChild(h);
    const p = document.createElement('p');
    p.id = 'retime';
    p.dataset.method = r.method;
    p.textContent = `timing: ${r.method}${r.method !== 'none' ? `, ${fmt(r.duration_s)} s instead of the designed ${fmt(r.original_duration_s)} s (max rate change ${Math.round(r.max_sdot_deviation * 100)} %)` : ` (designed ${fmt(r.original_duration_s)} s)`}; uniform stretch ${fmt(r.stretch_duration_s)} s; fastest feasible ${fmt(r.fastest_duration_s)} s${r.reason ? `; ${r.reason}` : ''}`;
    box.appendChild(p);
  } else {
    const plan = report.report && report.report.plan;
    h.textContent = `${report.name} (scan): ${report.feasible ? 'FEASIBLE' : 'INFEASIBLE'}`;
    box.appendChild(h);
    if (plan) {
      const p = document.createElement('p');
      const fl = plan.flight || {};
      p.textContent = `path ${plan.status}: ${fmt(plan.length_m, 0)} m of ${fmt(plan.budget_m, 0)} m budget, coverage ${fmt(plan.coverage_along_path, 0)} of ${fmt(plan.coverage_max, 0)} sr along the path; flight ${fl.status}${fl.message ? ` (${fl.message})` : ''}, ${fmt(fl.duration_s, 1)} s, ${fl.triggers} images, ${fl.stops} stops`;
      box.appendChild(p);
    }
  }
  const list = (title, items) => {
    if (!items.length) return;
    const d = document.createElement('details');
    d.open = title.startsWith('violations') || title.startsWith('framing');
    d.innerHTML = `<summary>${title} (${items.length})</summary><ul></ul>`;
    for (const x of items) {
      const li = document.createElement('li');
      li.textContent = x;
      d.querySelector('ul').appendChild(li);
    }
    box.appendChild(d);
  };
  const viol = report.violations || (report.airspace && report.airspace.violations) || [];
  list('violations', viol.map((v) => `${v.quantity}: ${fmt(v.t_start)}–${fmt(v.t_end)} s, worst ${fmt(v.worst)} ${v.unit} at ${fmt(v.t_worst)} s (limit ${fmt(v.limit)})`));
  list('framing: the gimbal held at its stop', (report.framing || []).map((f) => `${f.quantity}: ${fmt(f.t_start)}–${fmt(f.t_end)} s, held ${fmt(f.held_s)} s, look off by up to ${fmt(f.off_max_deg)}° at ${fmt(f.t_worst)} s (stop ${fmt(f.limit)}°)`));
  list('warnings', report.warnings || []);
  if (report.kind === 'shot' && !hasSamples) {
    const p = document.createElement('p');
    p.className = 'note';
    p.textContent = 'This plan was made without samples: plan again (the page asks for samples) to see the plots and the coloured paths.';
    box.appendChild(p);
  }
  if (!hasPath) {
    const p = document.createElement('p');
    p.className = 'note';
    p.textContent = 'No flight path: this plan cannot be flown or exported as a tour.';
    box.appendChild(p);
  }
}

function plots(report, samples) {
  const box = $('plots');
  box.textContent = '';
  $('compare-state').textContent = '';
  if (!samples || !samples.length) {
    $('plots-panel').hidden = true;
    return;
  }
  $('plots-panel').hidden = false;
  for (const fig of feasibilityPlots(report, samples)) box.appendChild(fig);
  const curves = [{ name: `flown (${report.retime.method})`, ...progressCurve(samples) }];
  box.appendChild(progressPlot(report.retime, curves));
  current.curves = curves;
  $('compare').hidden = report.retime.method === 'none';
  refreshProgress(current).catch((e) => showError('plan-error', e));
}

/**
 * The progress curves of the other timings of the same mission already planned with
 * samples: the designed (`retime: off`) and the uniformly stretched (`stretch`) ones.
 */
async function comparisonCurves(c) {
  const { plans } = await api('GET', '/plans');
  const out = [];
  for (const [mode, name] of [['off', 'designed'], ['stretch', 'stretched']]) {
    const p = plans.find((x) => x.details.mission_id === c.mission.id && x.id !== c.planId && x.details.options && x.details.options.retime === mode && x.details.options.samples);
    if (!p) continue;
    const s = (await api('GET', `/plans/${p.id}/samples`)).samples;
    out.push({ name, ...progressCurve(s) });
  }
  return out;
}

/** Redraws the progress plot with the flown curve and the other timings planned. */
async function refreshProgress(c) {
  const curves = [...c.curves, ...(await comparisonCurves(c))];
  if (current !== c) return curves.length;
  const old = $('plots').querySelector('.progress');
  if (old) old.replaceWith(progressPlot(c.report.retime, curves));
  return curves.length;
}

/** Plans the designed and stretched timings of the same mission to compare. */
$('compare').addEventListener('click', async () => {
  const c = current;
  const state = $('compare-state');
  state.textContent = 'planning the designed and stretched timings…';
  // Both at once: the daemon runs up to planner.max_jobs side by side.
  const modes = ['off', 'stretch'];
  const jobs = await Promise.all(modes.map((mode) => missions.plan(c.mission, { samples: true, retime: mode }, { primary: false })));
  const failed = modes.filter((_, k) => !jobs[k] || jobs[k].state !== 'done');
  if (failed.length) {
    state.textContent = `the ${failed.join(' and ')} timing could not be planned`;
    return;
  }
  await missions.listPlans();
  const n = await refreshProgress(c);
  state.textContent = `${n} timings on the progress plot`;
});

// ---- Scrub and play ----

let playing = null;
function setTime(t) {
  $('time').value = String(t);
  $('time-label').textContent = `${t.toFixed(2)} s`;
  for (const v of flat) v.setTime(t);
  view3d.setTime(t);
}
$('time').addEventListener('input', (e) => setTime(+e.target.value));
$('play').addEventListener('click', () => {
  if (playing) {
    cancelAnimationFrame(playing);
    playing = null;
    $('play').textContent = '▶';
    return;
  }
  $('play').textContent = '❚❚';
  let last = performance.now();
  const end = +$('time').max;
  if (+$('time').value >= end) setTime(0);
  const step = (now) => {
    const t = Math.min(+$('time').value + (now - last) / 1000, end);
    last = now;
    setTime(t);
    if (t < end) playing = requestAnimationFrame(step);
    else {
      playing = null;
      $('play').textContent = '▶';
    }
  };
  playing = requestAnimationFrame(step);
});

for (const b of document.querySelectorAll('.tabs button')) {
  b.addEventListener('click', () => {
    for (const x of document.querySelectorAll('.tabs button')) x.classList.toggle('on', x === b);
    const three = b.dataset.view === '3d';
    $('top').hidden = b.dataset.view !== 'top';
    $('side').hidden = b.dataset.view !== 'side';
    $('three').hidden = !three;
    view3d.show(three);
    if (three && view3d.error) {
      $('three-error').hidden = false;
      $('three-error').textContent = view3d.error;
    }
    if (!three) for (const v of flat) v.draw();
  });
}

// ---- Exports ----

for (const b of document.querySelectorAll('[data-export]')) {
  b.addEventListener('click', async () => {
    clearError('export-error');
    const kind = b.dataset.export;
    const origin = $('export-origin').value.trim();
    const q = origin && kind !== 'csv' && kind !== 'colmap-images.txt' ? `?origin=${encodeURIComponent(origin)}` : '';
    try {
      const r = await api('GET', `/plans/${current.planId}/export.${kind}${q}`, undefined, { raw: true });
      const blob = await r.blob();
      const name = (r.headers.get('Content-Disposition') || '').match(/filename="([^"]+)"/);
      const a = document.createElement('a');
      a.href = URL.createObjectURL(blob);
      a.download = name ? name[1] : `plan.${kind}`;
      document.body.appendChild(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    } catch (e) {
      showError('export-error', e, `${kind}: `);
    }
  });
}

// ---- Start ----

if (token()) {
  start().catch((e) => askToken(e.status === 401 ? null : e.message));
} else {
  askToken();
}
