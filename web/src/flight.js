// Flight: start (POST /flights, with the preflight's refusals shown), phase and progress
// from the flight events, the live vehicle (GET /vehicle, 4 Hz while a flight runs),
// pause / resume, and the full-stop control (POST /flight/stop), always on screen.

import { api } from './api.js';
import { $, showError, clearError, fmt } from './ui.js';

const ENDED = ['completed', 'stopped', 'aborted', 'refused'];
/** Below this speed the vehicle counts as at rest, m/s. */
const REST_MPS = 0.2;

export class Flight {
  /** `onVehicle(positionPlan|null)` moves the vehicle on the previews. */
  constructor({ onVehicle }) {
    this.onVehicle = onVehicle;
    this.plan = null;
    this.status = null;
    this.vehicle = null;
    this.pollTimer = null;
    $('fly').addEventListener('click', () => this.start());
    $('pause').addEventListener('click', () => this.command('pause'));
    $('resume').addEventListener('click', () => this.command('resume'));
    $('full-stop').addEventListener('click', () => this.fullStop());
  }

  /**
   * `framing`: the report's framing intervals (where the gimbal is held at its stop); with
   * any, the start request carries the operator's acceptance (the checkbox).
   */
  setPlan(planId, feasible, framing = []) {
    this.plan = planId;
    $('flight-panel').hidden = false;
    $('fly').disabled = !planId;
    $('fly').title = feasible ? '' : 'the plan is not feasible: the preflight will refuse it';
    const held = framing.reduce((a, f) => a + f.held_s, 0);
    const off = framing.reduce((a, f) => Math.max(a, f.off_max_deg), 0);
    $('accept-framing-row').hidden = !(planId && framing.length);
    $('accept-framing').checked = false;
    $('accept-framing-text').textContent = `accept the framing warning: the camera would look past the gimbal's range for ${fmt(held, 1)} s, off by up to ${fmt(off, 1)}°; fly with the gimbal held at its stop there`;
  }

  async load() {
    try {
      this.update(await api('GET', '/flight'));
    } catch (e) {
      if (e.status !== 404) throw e;
    }
    this.schedule();
  }

  async start() {
    clearError('flight-error');
    $('refusals').textContent = '';
    $('preflight').textContent = '';
    $('stop-banner').hidden = true;
    try {
      const body = { plan_id: this.plan };
      if (!$('accept-framing-row').hidden) body.accept_framing_warning = $('accept-framing').checked;
      const r = await api('POST', '/flights', body, { raw: 'conflict' });
      if (r.status === 409 && r.error === 'preflight') {
        this.showRefusals(r);
        return;
      }
      if (r.status === 409) {
        showError('flight-error', { message: r.message, code: r.error });
        return;
      }
      this.update(r);
    } catch (e) {
      showError('flight-error', e);
    }
  }

  showRefusals(r) {
    $('preflight').textContent = '';
    const box = $('refusals');
    box.innerHTML = '<h3>The preflight refused the flight; nothing moved</h3><table><thead><tr><th>check</th><th>why</th></tr></thead><tbody></tbody></table>';
    for (const x of r.refusals) {
      const tr = document.createElement('tr');
      tr.innerHTML = '<td></td><td></td>';
      tr.children[0].textContent = x.check;
      tr.children[1].textContent = x.reason;
      box.querySelector('tbody').appendChild(tr);
    }
  }

  async command(c) {
    clearError('flight-error');
    try {
      this.update(await api('POST', `/flight/${c}`));
    } catch (e) {
      showError('flight-error', e);
    }
  }

  /** One tap: stop on the path. Shows the answer in the banner at once. */
  async fullStop() {
    const banner = $('stop-banner');
    banner.hidden = false;
    banner.className = 'stop-banner pending';
    banner.textContent = 'FULL STOP sent…';
    try {
      this.update(await api('POST', '/flight/stop'));
    } catch (e) {
      banner.className = 'stop-banner info';
      banner.textContent = e.code === 'no-flight' ? `No flight is running: nothing to stop (${e.message})` : `Full stop failed: ${e.message}`;
    }
  }

  /** A flight status (POST answers, GET /flight, `flight` events). */
  update(f) {
    this.status = f;
    if (f.refusals && f.refusals.length) this.showRefusals(f);
    $('phase').textContent = f.phase;
    $('phase').dataset.phase = f.phase;
    const fo = f.follower;
    $('follower').textContent = fo ? `· follower ${fo.state}, time scale ${fmt(fo.time_scale)}, plan time ${fmt(fo.plan_time_s, 1)} s` : '';
    $('flight-progress').value = f.progress || 0;
    $('flight-progress-label').textContent = `${Math.round((f.progress || 0) * 100)} % of ${fmt(f.plan_duration_s, 1)} s · flight ${f.id} of ${f.mission}`;
    // The preflight passed once the flight is past it.
    if (f.phase !== 'preflight' && f.phase !== 'refused') {
      $('preflight').textContent = `preflight of flight ${f.id}: every check passed`;
      $('preflight').className = 'ok';
      $('refusals').textContent = '';
    }
    const ol = $('phases');
    ol.textContent = '';
    for (const p of f.phases || []) {
      const li = document.createElement('li');
      li.textContent = `${p.name} at ${fmt(p.start_s, 1)} s for ${fmt(p.duration_s, 1)} s`;
      ol.appendChild(li);
    }
    const running = !ENDED.includes(f.phase);
    $('pause').disabled = !running;
    $('resume').disabled = !running;
    $('fly').disabled = running || !this.plan;
    document.body.dataset.flight = f.phase;
    this.banner();
    this.schedule();
  }

  /** The state after a stop, unmistakable: a banner the width of the page. */
  banner() {
    const f = this.status;
    if (!f) return;
    const banner = $('stop-banner');
    const v = this.vehicle;
    const speed = v ? Math.hypot(v.speed_horizontal_mps, v.speed_vertical_mps) : NaN;
    const rest = Number.isFinite(speed) && speed < REST_MPS;
    const where = v ? ` Vehicle ${rest ? 'AT REST' : `moving ${fmt(speed, 1)} m/s`}, ${fmt(v.relative_alt_m, 1)} m above home.` : '';
    const fs = f.follower && f.follower.state;
    if (f.phase === 'stopped') {
      banner.hidden = false;
      banner.className = `stop-banner stopped${rest ? ' rest' : ''}`;
      banner.textContent = `STOPPED — flight ${f.id} ended on its path (${f.reason || 'operator stop'}).${where}`;
    } else if (!ENDED.includes(f.phase) && (fs === 'stopping' || fs === 'stopped')) {
      banner.hidden = false;
      banner.className = 'stop-banner pending';
      banner.textContent = `STOPPING — coming to rest on the path.${where}`;
    } else if (f.phase === 'aborted') {
      banner.hidden = false;
      banner.className = 'stop-banner stopped';
      banner.textContent = `ABORTED — ${f.reason || ''}.${where}`;
    } else if (!banner.classList.contains('info')) {
      banner.hidden = true;
    }
  }

  /** Polls the vehicle: 4 Hz while a flight runs or its end is fresh, else every 2 s. */
  schedule() {
    const f = this.status;
    const busy = f && (!ENDED.includes(f.phase) || Date.now() - (this.endedAt || Date.now()) < 15000);
    if (f && ENDED.includes(f.phase) && !this.endedAt) this.endedAt = Date.now();
    if (f && !ENDED.includes(f.phase)) this.endedAt = null;
    const period = busy ? 250 : 2000;
    if (this.pollTimer && this.period === period) return;
    clearInterval(this.pollTimer);
    this.period = period;
    this.pollTimer = setInterval(() => this.pollVehicle(), period);
  }

  async pollVehicle() {
    try {
      const v = await api('GET', '/vehicle');
      this.vehicle = v;
      const speed = Math.hypot(v.speed_horizontal_mps, v.speed_vertical_mps);
      const el = $('vehicle-state');
      el.dataset.speed = speed.toFixed(3);
      el.dataset.rest = String(speed < REST_MPS);
      if (v.position_plan_m) el.dataset.pos = JSON.stringify(v.position_plan_m);
      else delete el.dataset.pos;
      el.textContent = `vehicle: ${v.armed ? 'armed' : 'disarmed'}, ${fmt(v.relative_alt_m, 1)} m above home, ${fmt(speed, 2)} m/s${speed < REST_MPS ? ' (at rest)' : ''}${v.position_plan_m ? ` · plan frame (${v.position_plan_m.map((x) => x.toFixed(1)).join(', ')}) m` : ''}${v.alive ? '' : ' · LINK NOT ALIVE'}`;
      this.onVehicle(v.position_plan_m);
      this.banner();
      this.schedule();
    } catch (e) {
      $('vehicle-state').textContent = `vehicle: ${e.message}`;
    }
  }
}
