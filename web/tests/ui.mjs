// The operator page in headless Chromium (playwright-core), against a running daemon, link
// and simulated autopilot; run by tests/web_ui.rs, which starts and stops those.
//
// Environment: FLIGHTD_URL, FLIGHTD_TOKEN, SHOT (a Horus shot file), BAD (a mission file
// the daemon refuses), SCAN and SCENE (a scan mission and its scene mesh), SCREENSHOTS (a
// directory), CHROMIUM (the browser's executable).
// Prints one JSON line of what it saw and exits 0, or prints the failure and exits 1.
// Every wait is on a condition with a generous timeout; nothing sleeps.

import { chromium } from 'playwright-core';
import { readFileSync, mkdirSync } from 'node:fs';
import { basename, join } from 'node:path';

const env = (k) => {
  const v = process.env[k];
  if (!v) throw new Error(`${k} is not set (tests/web_ui.rs sets it)`);
  return v;
};
const base = env('FLIGHTD_URL');
const token = env('FLIGHTD_TOKEN');
const shotPath = env('SHOT');
const badPath = env('BAD');
const scanPath = env('SCAN');
const scenePath = env('SCENE');
const shots = env('SCREENSHOTS');
mkdirSync(shots, { recursive: true });

const seen = { external: [], pageErrors: [] };
/** When each step ended, s since the start: where the time goes. */
const started = Date.now();
const steps = {};
const mark = (name) => {
  steps[name] = (Date.now() - started) / 1000;
  console.error(`step ${name} at ${steps[name]} s`); // what a killed run got through
};
const LONG = 120_000;

function check(cond, what) {
  if (!cond) throw new Error(`check failed: ${what}`);
}

function watch(page) {
  page.on('request', (r) => {
    const u = r.url();
    if (!u.startsWith(base) && !u.startsWith('blob:') && !u.startsWith('data:')) seen.external.push(u);
  });
  page.on('pageerror', (e) => seen.pageErrors.push(e.message));
}

/** The vehicle's plan-frame position as the page shows it, or null. */
async function vehiclePos(page) {
  const pos = await page.getAttribute('#vehicle-state', 'data-pos');
  return pos ? JSON.parse(pos) : null;
}

let page = null;
/** What the page shows of the flight, for a failure's report. */
async function flightState() {
  if (!page) return null;
  const text = async (sel) => (await page.$(sel)) ? page.textContent(sel) : null;
  await page.screenshot({ path: join(shots, 'failure.png'), fullPage: true }).catch(() => {});
  return {
    phase: await text('#phase'),
    follower: await text('#follower'),
    progress: await text('#flight-progress-label'),
    vehicle: await text('#vehicle-state'),
    banner: await text('#stop-banner'),
    phases: await text('#phases'),
    flightError: await text('#flight-error'),
  };
}

const browser = await chromium.launch({
  executablePath: env('CHROMIUM'),
  args: ['--enable-unsafe-swiftshader', '--use-angle=swiftshader', '--no-sandbox'],
});
try {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 }, acceptDownloads: true });
  page = await context.newPage();
  page.setDefaultTimeout(LONG);
  watch(page);

  // Login: a wrong token is refused, the right one kept for the session.
  await page.goto(`${base}/`);
  await page.waitForSelector('#login:not([hidden])');
  await page.screenshot({ path: join(shots, '01-login.png') });
  await page.fill('#token', 'not-the-token');
  await page.click('#login-form button[type=submit]');
  await page.waitForSelector('#login-error:not([hidden])');
  await page.fill('#token', token);
  await page.click('#login-form button[type=submit]');
  await page.waitForSelector('#login', { state: 'hidden' });
  check((await page.evaluate(() => sessionStorage.getItem('flightd-token'))) === token, 'the token is kept in sessionStorage');
  await page.waitForSelector('#link-state[data-ok="true"]');
  mark('logged-in');

  // A bad file: the error names the field; the list does not change.
  const before = await page.locator('#missions li').count();
  await page.setInputFiles('#file', badPath);
  await page.waitForSelector('#upload-error:not([hidden])');
  const badText = await page.textContent('#upload-error');
  const badField = await page.textContent('#upload-error .field code');
  check(badField.length > 0, `the error names a field: ${badText}`);
  check((await page.locator('#missions li').count()) === before, 'a refused file adds no mission');
  await page.screenshot({ path: join(shots, '02-bad-file.png') });
  mark('bad-file');

  // The shot, dropped on the drop zone: uploaded, planned (progress bar), retimed.
  const text = readFileSync(shotPath, 'utf8');
  const dt = await page.evaluateHandle(([t, name]) => {
    const d = new DataTransfer();
    d.items.add(new File([t], name, { type: 'application/json' }));
    return d;
  }, [text, basename(shotPath)]);
  await page.dispatchEvent('#drop', 'drop', { dataTransfer: dt });
  await page.waitForSelector('#job-progress:not([hidden])');
  await page.waitForSelector('#verdict');
  check(!(await page.isVisible('#upload-error')), 'the shot was accepted');
  check((await page.locator('#missions li').count()) === before + 1, 'the shot is listed');
  const verdict = await page.textContent('#verdict');
  const method = await page.getAttribute('#retime', 'data-method');
  check(method === 'progress-curve', `the shot is retimed (method ${method})`);
  const jobState = await page.getAttribute('#job-progress', 'data-state');
  check(jobState === 'done', `the job ended done (${jobState})`);

  // Plots: thrust, speed, tilt, gimbal, progress; limit lines on the four feasibility plots.
  const plots = await page.$$eval('.plot', (figs) => figs.map((f) => ({
    title: f.dataset.title,
    limits: f.querySelectorAll('.limit').length,
    series: f.querySelectorAll('.series').length,
  })));
  check(plots.length === 5, `five plots (${JSON.stringify(plots)})`);
  for (const p of plots.slice(0, 4)) check(p.limits > 0 && p.series > 0, `limit lines and curves on ${p.title}`);
  check(plots[4].series >= 1, 'a progress curve');
  await page.locator('#plots-panel').screenshot({ path: join(shots, '03-plots.png') });
  mark('planned');

  // The designed and stretched timings planned too: three progress curves on one plot.
  await page.click('#compare');
  await page.waitForFunction(() => document.querySelectorAll('.plot.progress .series').length === 3);
  // The designed timing breaks the climb limit: its plots highlight the violations.
  await page.click('#plans li button:has-text("timing off")');
  await page.waitForFunction(() => document.getElementById('retime')?.dataset.method === 'none');
  const violations = await page.locator('.plot .violation').count();
  const overLimit = await page.locator('.plot .over').count();
  check(violations > 0 && overLimit > 0, `the design's violations are highlighted (${violations} intervals, ${overLimit} curves)`);
  await page.locator('#plots-panel').screenshot({ path: join(shots, '03b-designed-violations.png') });
  // The preflight refuses to fly it, saying why; nothing moves.
  await page.click('#fly');
  await page.waitForSelector('#refusals table');
  const refusal = await page.textContent('#refusals');
  check(refusal.includes('plan') && refusal.includes('infeasible'), `the refusal names the plan check: ${refusal}`);
  // Back to the retimed plan, which flies.
  await page.click("#plans li button:has-text(\"timing the mission's\")");
  await page.waitForFunction(() => document.getElementById('retime')?.dataset.method === 'progress-curve');
  mark('compared');

  // Preview: scrub half way; the 3-D view.
  await page.locator('#preview-panel').scrollIntoViewIfNeeded();
  await page.$eval('#time', (el) => {
    el.value = String(+el.max / 2);
    el.dispatchEvent(new Event('input'));
  });
  const label = await page.textContent('#time-label');
  check(label !== '0.00 s', `scrubbed to ${label}`);
  await page.screenshot({ path: join(shots, '04-top-view.png') });
  await page.click('.tabs button[data-view="side"]');
  await page.screenshot({ path: join(shots, '04b-side-view.png') });
  await page.click('.tabs button[data-view="3d"]');
  const webgl = await page.waitForFunction(() => document.querySelector('#three canvas') || !document.getElementById('three-error').hidden);
  const view3d = (await page.$('#three canvas')) ? 'webgl' : await page.textContent('#three-error');
  await page.screenshot({ path: join(shots, '05-3d-view.png') });
  await webgl.dispose();
  mark('previews');
  await page.click('.tabs button[data-view="side"]');

  // Fly: the vehicle moves on the preview (take-off and transit); in the shot, pause,
  // resume and the full stop — each step waits only for the page to show the last, so the
  // stop comes early in the 39 s shot; the vehicle stops.
  await page.click('#fly');
  await page.waitForFunction(() => ['takeoff', 'transit', 'shot'].includes(document.getElementById('phase').textContent));
  await page.waitForSelector('#vehicle-state[data-pos]');
  const p0 = await vehiclePos(page);
  check((await page.textContent('#preflight')).includes('every check passed'), 'the preflight passed');
  await page.waitForFunction(
    (p) => {
      const s = document.getElementById('vehicle-state').dataset.pos;
      if (!s) return false;
      const q = JSON.parse(s);
      return Math.hypot(q[0] - p[0], q[1] - p[1], q[2] - p[2]) > 2;
    },
    p0,
    { timeout: LONG },
  );
  const p1 = await vehiclePos(page);
  await page.locator('#preview-panel').scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(shots, '06-flying.png') });
  mark('moved');
  await page.waitForFunction(() => document.getElementById('phase').textContent === 'shot', null, { timeout: LONG });
  mark('shot');
  await page.click('#pause');
  await page.waitForFunction(() => document.getElementById('follower').textContent.includes('follower paused'));
  mark('paused');
  await page.click('#resume');
  await page.waitForFunction(() => document.getElementById('follower').textContent.includes('follower flying'));
  mark('resumed');
  await page.click('#full-stop');
  await page.waitForSelector('#stop-banner.stopped', { timeout: LONG });
  await page.waitForSelector('#vehicle-state[data-rest="true"]', { timeout: LONG });
  await page.waitForSelector('#stop-banner.stopped.rest', { timeout: LONG });
  mark('stopped');
  const banner = await page.textContent('#stop-banner');
  const phase = await page.textContent('#phase');
  check(phase === 'stopped', `the flight ended stopped (${phase})`);
  await page.screenshot({ path: join(shots, '07-stopped.png') });

  // Exports from the page: a KML download named after the mission.
  const [download] = await Promise.all([page.waitForEvent('download'), page.click('[data-export="kml"]')]);
  const kmlName = download.suggestedFilename();
  check(kmlName.endsWith('.kml'), `a KML download (${kmlName})`);

  // A scan: its scene and mission stored through the API (the page uploads missions
  // only), then opened, planned with the progress bar and previewed in the page: the
  // scene mesh and the coverage heat map (a point per surface sample) in the 3-D view.
  const auth = { Authorization: `Bearer ${token}` };
  const sceneName = basename(scenePath).replace(/\.[^.]*$/, '');
  let r = await fetch(`${base}/scenes?name=${sceneName}`, { method: 'POST', headers: auth, body: readFileSync(scenePath) });
  check(r.ok, `the scene is stored (${r.status} ${await r.text()})`);
  r = await fetch(`${base}/missions`, { method: 'POST', headers: auth, body: readFileSync(scanPath, 'utf8') });
  const scanMeta = await r.json();
  check(r.ok, `the scan mission is stored (${r.status} ${JSON.stringify(scanMeta)})`);
  await page.reload();
  await page.waitForSelector('#login', { state: 'hidden' });
  await page.waitForSelector(`#missions li[data-id="${scanMeta.id}"]`);
  const listed = await page.locator('#missions li').count();
  await page.click(`#missions li[data-id="${scanMeta.id}"] .name`);
  await page.waitForSelector('#plan-panel:not([hidden])');
  await page.click('#plan-btn');
  await page.waitForSelector('#job-progress:not([hidden])');
  await page.waitForFunction(() => (document.getElementById('verdict')?.textContent || '').includes('(scan)'), null, { timeout: LONG });
  await page.waitForFunction(() => Number(document.body.dataset.heatmap) > 0);
  const heatmap = Number(await page.evaluate(() => document.body.dataset.heatmap));
  const scanPlanId = await page.evaluate(() => document.body.dataset.plan);
  r = await fetch(`${base}/plans/${scanPlanId}`, { headers: auth });
  const scanPlan = await r.json();
  const stored = scanPlan.report && scanPlan.report.plan && scanPlan.report.plan.surface_samples;
  check(Array.isArray(stored) && stored.length === heatmap, `a heat-map point per surface sample of the report (${heatmap} shown, ${stored && stored.length} in the report)`);
  await page.waitForFunction((n) => document.body.dataset.sceneMesh === n, sceneName);
  const scanNote = await page.textContent('#scan-note');
  check(scanNote.includes('heat map'), `the scan note explains the heat map: ${scanNote}`);
  const scanVerdict = await page.textContent('#verdict');
  await page.click('.tabs button[data-view="3d"]');
  await page.waitForFunction(() => document.querySelector('#three canvas') || !document.getElementById('three-error').hidden);
  await page.locator('#preview-panel').scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(shots, '07b-scan-heat-map.png') });
  mark('scan');

  // Delete the scan mission from the list (confirmed): it is gone from the page and the
  // store.
  page.once('dialog', (d) => d.accept());
  await page.click(`#missions li[data-id="${scanMeta.id}"] .del`);
  await page.waitForFunction((id) => !document.querySelector(`#missions li[data-id="${id}"]`), scanMeta.id);
  check((await page.locator('#missions li').count()) === listed - 1, 'one mission fewer in the list');
  r = await fetch(`${base}/missions/${scanMeta.id}`, { headers: auth });
  check(r.status === 404, `the deleted mission is gone from the store (${r.status})`);
  mark('deleted');

  // A shot whose look rises above the gimbal's stop (framing, not flight): the page says
  // it is flyable with a framing warning and sends the operator's acceptance (the checkbox)
  // with the start. The starts are answered here, not by the daemon, so that nothing flies
  // and the stopped flight above stays the daemon's last.
  const up = JSON.stringify({
    format: 'flightd/mission@1', kind: 'shot', name: 'looking-up',
    keyframes: [
      { t: 0, look_from: [0, 0, 20], look_at: [0, 30, 25] },
      { t: 10, look_from: [20, 0, 20], look_at: [20, 30, 25] },
    ],
  });
  r = await fetch(`${base}/missions`, { method: 'POST', headers: auth, body: up });
  const upMeta = await r.json();
  check(r.ok, `the framing mission is stored (${r.status} ${JSON.stringify(upMeta)})`);
  await page.reload();
  await page.waitForSelector('#login', { state: 'hidden' });
  await page.waitForSelector(`#missions li[data-id="${upMeta.id}"]`);
  await page.click(`#missions li[data-id="${upMeta.id}"] .name`);
  await page.waitForSelector('#plan-panel:not([hidden])');
  await page.click('#plan-btn');
  await page.waitForFunction(() => (document.getElementById('verdict')?.textContent || '').includes('looking-up'), null, { timeout: LONG });
  const framingVerdict = await page.textContent('#verdict');
  check(framingVerdict.includes('FLYABLE WITH A FRAMING WARNING'), `the verdict names the framing warning: ${framingVerdict}`);
  check(await page.isVisible('#accept-framing-row'), 'the acceptance is offered');
  check(!(await page.isChecked('#accept-framing')), 'and not ticked');
  const starts = [];
  await page.route('**/flights', async (route) => {
    const body = JSON.parse(route.request().postData());
    starts.push(body);
    const refusals = body.accept_framing_warning ? [] : [{ check: 'framing', reason: 'not accepted' }];
    await route.fulfill({ status: 409, contentType: 'application/json', body: JSON.stringify({ error: 'preflight', message: 'refused', refusals }) });
  });
  const start = () => Promise.all([page.waitForResponse((x) => x.url().endsWith('/flights')), page.click('#fly')]);
  await start();
  await page.waitForFunction(() => (document.getElementById('refusals').textContent || '').includes('framing'));
  await page.check('#accept-framing');
  await start();
  await page.waitForSelector('#refusals table');
  await page.unroute('**/flights');
  check(starts.length === 2 && starts[0].accept_framing_warning === false && starts[1].accept_framing_warning === true,
    `the starts carry the acceptance as ticked: ${JSON.stringify(starts)}`);
  page.once('dialog', (d) => d.accept());
  await page.click(`#missions li[data-id="${upMeta.id}"] .del`);
  await page.waitForFunction((id) => !document.querySelector(`#missions li[data-id="${id}"]`), upMeta.id);
  mark('framing');

  // Phone size: the same tab at 390×844, reloaded (the token stays in the tab's
  // sessionStorage: no login); the stop shows, and the full-stop control is on screen
  // without scrolling.
  await page.setViewportSize({ width: 390, height: 844 });
  await page.reload();
  const pp = page;
  await pp.waitForSelector('#login', { state: 'hidden' });
  await pp.waitForSelector('#stop-banner.stopped');
  const box = await pp.locator('#full-stop').boundingBox();
  const scrollY = await pp.evaluate(() => window.scrollY);
  const onTop = await pp.evaluate(() => {
    const b = document.getElementById('full-stop').getBoundingClientRect();
    return document.elementFromPoint(b.x + b.width / 2, b.y + b.height / 2) === document.getElementById('full-stop');
  });
  check(scrollY === 0, 'not scrolled');
  check(box && box.x >= 0 && box.y >= 0 && box.x + box.width <= 390 && box.y + box.height <= 844, `the full stop is inside the 390×844 viewport: ${JSON.stringify(box)}`);
  check(box.height >= 60 && box.width >= 200, `the full stop is large: ${JSON.stringify(box)}`);
  check(onTop, 'nothing covers the full stop');
  await pp.screenshot({ path: join(shots, '08-phone.png') });
  // And it stays on screen when the page is scrolled.
  await pp.evaluate(() => window.scrollTo(0, document.body.scrollHeight));
  const box2 = await pp.locator('#full-stop').boundingBox();
  check(box2.y + box2.height <= 844 && box2.y >= 0, 'the full stop stays on screen when scrolled');
  mark('phone');

  check(seen.external.length === 0, `nothing loaded from outside the daemon: ${seen.external.join(', ')}`);
  check(seen.pageErrors.length === 0, `no script errors: ${seen.pageErrors.join(' | ')}`);
  console.log(JSON.stringify({ ok: true, steps, verdict, method, plots, violations, refusal, kmlName, view3d, badText, moved: [p0, p1], banner, scanVerdict, heatmap, framingVerdict, phone: box }));
} catch (e) {
  console.log(JSON.stringify({ ok: false, steps, error: String(e && e.stack ? e.stack : e), seen, page: await flightState().catch((x) => String(x)) }));
  process.exitCode = 1;
} finally {
  await browser.close();
}
