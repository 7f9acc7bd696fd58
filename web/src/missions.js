// Missions: upload (file chooser or drag and drop), list, delete, plan with a progress bar
// fed by the job events of GET /events, and the plans of the selected mission.

import { api } from './api.js';
import { $, showError, clearError } from './ui.js';

export class Missions {
  /** `onOpenPlan(planId, mission)` opens a plan; `onSelect(mission)` a mission. */
  constructor({ onOpenPlan, onSelect }) {
    this.onOpenPlan = onOpenPlan;
    this.onSelect = onSelect;
    this.selected = null;
    this.job = null;
    this.jobWaiters = new Map();
    const drop = $('drop');
    $('file').addEventListener('change', (e) => {
      if (e.target.files[0]) this.upload(e.target.files[0]);
      e.target.value = '';
    });
    drop.addEventListener('dragover', (e) => {
      e.preventDefault();
      drop.classList.add('over');
    });
    drop.addEventListener('dragleave', () => drop.classList.remove('over'));
    drop.addEventListener('drop', (e) => {
      e.preventDefault();
      drop.classList.remove('over');
      const f = e.dataTransfer.files[0];
      if (f) this.upload(f);
    });
    $('plan-btn').addEventListener('click', () => this.plan(this.selected, this.options()));
  }

  options() {
    const o = { samples: true };
    if ($('retime-mode').value) o.retime = $('retime-mode').value;
    return o;
  }

  async refresh() {
    const { missions } = await api('GET', '/missions');
    const ul = $('missions');
    ul.textContent = '';
    for (const m of missions) {
      const li = document.createElement('li');
      li.dataset.id = m.id;
      if (this.selected && this.selected.id === m.id) li.classList.add('on');
      const kind = m.details.kind === 'shot' ? `shot, ${(+m.details.duration_s).toFixed(1)} s, ${m.details.keyframes} keyframes` : `scan of ${m.details.scene}`;
      li.innerHTML = '<button type="button" class="name"></button> <span class="meta"></span> <button type="button" class="del quiet">Delete</button>';
      li.querySelector('.name').textContent = m.name;
      li.querySelector('.meta').textContent = `${kind} · ${m.format}`;
      li.querySelector('.name').addEventListener('click', () => this.select(m));
      li.querySelector('.del').addEventListener('click', () => this.remove(m));
      ul.appendChild(li);
    }
    this.missions = missions;
    return missions;
  }

  /** Uploads a file; on success selects the mission and plans it. */
  async upload(file) {
    clearError('upload-error');
    const text = await file.text();
    try {
      const meta = await api('POST', '/missions', text);
      await this.refresh();
      await this.select(meta);
      await this.plan(meta, this.options());
    } catch (e) {
      showError('upload-error', e, `${file.name}: `);
    }
  }

  async remove(m) {
    if (!confirm(`Delete mission ${m.name} and its plans?`)) return;
    try {
      await api('DELETE', `/missions/${m.id}`);
      if (this.selected && this.selected.id === m.id) {
        this.selected = null;
        this.onSelect(null);
      }
      await this.refresh();
    } catch (e) {
      showError('upload-error', e);
    }
  }

  async select(m) {
    this.selected = m;
    for (const li of $('missions').children) li.classList.toggle('on', li.dataset.id === m.id);
    const full = await api('GET', `/missions/${m.id}`);
    this.selected.keyframes = full.keyframes || [];
    this.selected.doc = full.mission;
    $('plan-panel').hidden = false;
    $('plan-title').textContent = `Plan: ${m.name}`;
    clearError('plan-error');
    this.onSelect(this.selected);
    await this.listPlans();
  }

  async listPlans() {
    const m = this.selected;
    const { plans } = await api('GET', '/plans');
    const mine = plans.filter((p) => p.details.mission_id === m.id);
    const ul = $('plans');
    ul.textContent = '';
    for (const p of mine) {
      const li = document.createElement('li');
      const o = p.details.options || {};
      li.innerHTML = '<button type="button" class="quiet"></button>';
      li.querySelector('button').textContent = `open plan (timing ${o.retime || "the mission's"}${o.samples ? ', samples' : ''}) — ${!p.details.feasible ? 'INFEASIBLE' : p.details.framing ? 'flyable, framing warning' : 'feasible'}`;
      li.querySelector('button').addEventListener('click', () => this.onOpenPlan(p.id, m));
      ul.appendChild(li);
    }
    return mine;
  }

  /**
   * Submits a plan job; resolves to the finished job (done, failed, …). A `primary` job
   * drives the progress bar and opens its plan when done.
   */
  async plan(m, options, { primary = true } = {}) {
    clearError('plan-error');
    let job;
    try {
      job = await api('POST', `/missions/${m.id}/plan`, options);
    } catch (e) {
      showError('plan-error', e);
      return null;
    }
    if (primary) this.showJob(job);
    const done = await this.waitJob(job.id, primary);
    if (done.state === 'done' && primary) {
      await this.listPlans();
      await this.onOpenPlan(done.plan_id, m);
    } else if (done.state !== 'done') {
      showError('plan-error', { message: `planning ${done.state}${done.error ? `: ${done.error}` : ''}` });
    }
    return done;
  }

  showJob(job) {
    const bar = $('job-progress');
    bar.hidden = false;
    bar.value = job.fraction || 0;
    bar.dataset.state = job.state;
    $('job-stage').textContent = `job ${job.id}: ${job.state}${job.stage ? ` · ${job.stage}` : ''} ${Math.round((job.fraction || 0) * 100)} %`;
  }

  /** A job event of GET /events. */
  jobEvent(job) {
    const w = this.jobWaiters.get(job.id);
    if (!w) return;
    if (w.primary) this.showJob(job);
    if (!['queued', 'running'].includes(job.state)) w.resolve(job);
  }

  /** Waits for a job's end: by its events, and by asking every 2 s should one be missed. */
  waitJob(id, primary) {
    return new Promise((resolve) => {
      let finished = false;
      const end = (job) => {
        if (finished) return;
        finished = true;
        clearInterval(poll);
        this.jobWaiters.delete(id);
        if (primary) this.showJob(job);
        resolve(job);
      };
      this.jobWaiters.set(id, { resolve: end, primary });
      const poll = setInterval(async () => {
        try {
          const j = await api('GET', `/jobs/${id}`);
          if (!['queued', 'running'].includes(j.state)) end(j);
        } catch {
          /* the events will tell */
        }
      }, 2000);
    });
  }
}
