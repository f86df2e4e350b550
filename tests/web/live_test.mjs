// The live page in a real browser: mixmatch-server --web-port with the repository's models and
// the SBU data set, headless Debian chromium driven by playwright-core. Checks that the page
// loads the models and leaders, that a stream runs through the WebSocket bridge and both
// skeletons are drawn (canvas pixels), that a slider change mid-stream changes the follower
// (against a second run with the same frames and no change: identical before the change,
// different after it), that stopping ends the stream OK, and that a bad upload shows an error
// with the file's name and line.
//
//   node tests/web/live_test.mjs MIXMATCH_SERVER_BIN MODELS_DIR [SCREENSHOT.png]
// Exit 0 pass, 1 fail, 77 skipped (no chromium, playwright-core or SBU data set).
import { spawn } from 'node:child_process';
import { existsSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';

import { check, chromiumOrSkip, finish } from './harness.mjs';

const here = dirname(fileURLToPath(import.meta.url));

const [serverBin, modelsDir, shotPath] = process.argv.slice(2);
const sbu = process.env.MIXMATCH_SBU_DIR || join(here, '..', '..', '..', 'shared', 'data', 'sbu');
if (!existsSync(sbu)) { console.log(`SKIP: no SBU data set at ${sbu}`); process.exit(77); }
const launch = chromiumOrSkip();

// The server on free loopback ports; its log names the live page's port.
const server = spawn(serverBin, ['--models', modelsDir, '--host', '127.0.0.1', '--port', '0',
  '--metrics-port', '-1', '--web-port', '0', '--sbu-dir', sbu], { stdio: ['ignore', 'pipe', 'pipe'] });
let log = '';
const port = await new Promise((resolve, reject) => {
  const t = setTimeout(() => reject(new Error('no live page port in the log:\n' + log)), 20000);
  const on = (d) => {
    log += d;
    const m = log.match(/live page on http:\/\/127\.0\.0\.1:(\d+)\//);
    if (m && /models serving/.test(log)) { clearTimeout(t); resolve(Number(m[1])); }
  };
  server.stdout.on('data', on);
  server.stderr.on('data', on);
  server.on('exit', (code) => reject(new Error(`server exited ${code}:\n${log}`)));
});

const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 900, height: 520 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForFunction(() => window.mixmatchLive && mixmatchLive.ready && mixmatchLive.leader, null, { timeout: 20000 });
  const info = await page.evaluate(() => ({ model: mixmatchLive.model.name + '/' + mixmatchLive.model.version,
    leaders: mixmatchLive.leaders.length, sliders: document.querySelectorAll('#sliders input').length }));
  check(info.leaders >= 100 && info.sliders === 6,
    `the page lists ${info.leaders} leaders and 6 label sliders for ${info.model}`);
  check(errors.length === 0, `no script errors (${errors.join('; ')})`);

  // Run 1: kicking throughout. Run 2: the same, then hugging from frame 12 (set while playing).
  const run = async (changeAt) => {
    await page.evaluate(() => mixmatchLive.setLabel([1, 0, 0, 0, 0, 0]));
    await page.evaluate(() => mixmatchLive.start());
    if (changeAt >= 0) {
      await page.waitForFunction((n) => mixmatchLive.sent >= n, changeAt, { timeout: 10000 });
      await page.evaluate(() => mixmatchLive.setLabel([0, 0, 0, 1, 0, 0]));
    }
    await page.waitForFunction(() => mixmatchLive.received >= 30, null, { timeout: 15000 });
    if (changeAt >= 0 && shotPath) await page.screenshot({ path: shotPath });
    await page.evaluate(() => mixmatchLive.stop());
    await page.waitForFunction(() => mixmatchLive.status, null, { timeout: 10000 });
    return page.evaluate(() => ({ history: mixmatchLive.history, status: mixmatchLive.status,
      started: mixmatchLive.started, sent: mixmatchLive.sent }));
  };
  const a = await run(-1);
  check(a.started && a.started.modelName === 'sbu-online', `the stream started on ${a.started && a.started.modelName}/${a.started && a.started.modelVersion}`);
  check(a.status.code === 'OK', `stopping ends the stream ${a.status.code} (${a.status.message})`);
  check(a.history.length >= 30 && a.history.every((f, i) => f.seq === i && f.positions.length === 45),
    `${a.history.length} follower frames came back in order`);

  // Both skeletons are drawn: the canvas has the leader's blue and the follower's orange.
  const pixels = await page.evaluate(() => {
    const src = document.querySelector('#view canvas'), c = document.createElement('canvas');
    c.width = src.width; c.height = src.height;
    const g = c.getContext('2d'); g.drawImage(src, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const near = (i, [r, gg, b]) => { const s = (d[i] + d[i + 1] + d[i + 2]) / (r + gg + b);
      return s > 0.35 && s < 1.6 && Math.abs(d[i] - r * s) < 30 && Math.abs(d[i + 1] - gg * s) < 30 && Math.abs(d[i + 2] - b * s) < 30; };
    let blue = 0, orange = 0;
    for (let i = 0; i < d.length; i += 4) { blue += near(i, [59, 130, 246]); orange += near(i, [249, 115, 22]); }
    return { blue, orange };
  });
  check(pixels.blue > 150 && pixels.orange > 150, `leader and follower drawn (${pixels.blue} blue, ${pixels.orange} orange pixels)`);

  const b = await run(12);
  const dist = (p, q) => { let s = 0; for (let j = 0; j < p.length; j += 3) s += Math.hypot(p[j] - q[j], p[j + 1] - q[j + 1], p[j + 2] - q[j + 2]); return s / (p.length / 3); };
  const n = Math.min(a.history.length, b.history.length);
  let before = 0, after = 0;
  for (let i = 0; i < n; ++i) {
    const d = dist(a.history[i].positions, b.history[i].positions);
    if (i < 8) before = Math.max(before, d); else if (i >= 20) after = Math.max(after, d);
  }
  check(before < 1e-4, `same frames and label: the same follower before the change (${(100 * before).toFixed(4)} cm)`);
  check(after > 0.02, `a slider change moves the follower (${(100 * after).toFixed(1)} cm per joint by frame 20+)`);

  // A broken upload: the parser's message with the file's name and line.
  await page.setInputFiles('#upload', { name: 'broken.bvh', mimeType: 'text/plain',
    buffer: Buffer.from('HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n') });
  await page.waitForFunction(() => document.getElementById('error').textContent.length > 0, null, { timeout: 10000 });
  const err = await page.textContent('#error');
  check(/broken\.bvh:\d+/.test(err), `a bad upload shows the error: "${err.trim()}"`);
} finally {
  await browser.close();
  server.kill('SIGTERM');
}
finish();
