// The viewer page in a real browser: headless Debian chromium driven by playwright-core
// (viz/web/node_modules). Writes a two-person motion file, renders it with `mixmatch render
// --out x.html`, opens the page offline and checks what it draws, by its canvas pixels:
// both skeletons are drawn in their colours in every viewport, scrubbing moves the follower,
// playing advances the frames, and a page made from a broken file is never written.
//
//   node tests/web/viewer_test.mjs MIXMATCH_BIN [SCREENSHOT.png]
// Exit 0 pass, 1 fail, 77 skipped (no chromium or no playwright-core).
import { execFileSync, spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync, writeFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

import { check, chromiumOrSkip, finish } from './harness.mjs';

const [bin, shotPath] = process.argv.slice(2);
const launch = chromiumOrSkip();

// Two people 1.4 m apart facing each other; the follower raises its right hand over 30 frames.
const names = ['HEAD', 'NECK', 'TORSO', 'L_SHOULDER', 'L_ELBOW', 'L_HAND', 'R_SHOULDER', 'R_ELBOW',
  'R_HAND', 'L_HIP', 'L_KNEE', 'L_FOOT', 'R_HIP', 'R_KNEE', 'R_FOOT'];
const parents = [1, 2, -1, 1, 3, 4, 1, 6, 7, 2, 9, 10, 2, 12, 13];
const body = [[0, 1.65, 0], [0, 1.5, 0], [0, 1.2, 0], [0, 1.45, 0.2], [0, 1.2, 0.25], [0, 0.95, 0.25],
  [0, 1.45, -0.2], [0, 1.2, -0.25], [0, 0.95, -0.25], [0, 0.95, 0.1], [0, 0.5, 0.1], [0, 0.05, 0.1],
  [0, 0.95, -0.1], [0, 0.5, -0.1], [0, 0.05, -0.1]];
const T = 30;
const person = (x0, raise) => Array.from({ length: T }, (_, t) => body.flatMap(([x, y, z], j) =>
  j === 8 ? [x0 + x - 0.4 * raise * t / (T - 1), y + raise * t / (T - 1), 3 + z] : [x0 + x, y, 3 + z]));
const dir = mkdtempSync(join(tmpdir(), 'mixmatch-web-'));
const motion = join(dir, 'motion.json');
writeFileSync(motion, JSON.stringify({ fps: 15, units: 'metres', joints: names, parents,
  leader: person(-0.7, 0), follower: person(0.7, 0.9) }));
const page1 = join(dir, 'viewer.html');
execFileSync(bin, ['render', '--in', `${motion},${motion}`, '--names', 'real,generated',
  '--title', 'shaking_hands', '--out', page1], { stdio: 'inherit' });

// A broken file: the command fails with the file's name and writes nothing.
const broken = join(dir, 'broken.json');
writeFileSync(broken, '{"fps": 15, "leader": [[1, 2]');
const bad = spawnSync(bin, ['render', '--in', broken, '--out', join(dir, 'bad.html')], { encoding: 'utf8' });
check(bad.status === 4 && bad.stderr.includes('broken.json') && !existsSync(join(dir, 'bad.html')),
  `a broken motion file is refused with its name (exit ${bad.status}: ${bad.stderr.trim()})`);

const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 900, height: 500 } });
  const requests = [];
  page.on('request', r => { if (!r.url().startsWith('file:') && !r.url().startsWith('data:')) requests.push(r.url()); });
  const errors = [];
  page.on('pageerror', e => errors.push(String(e)));
  await page.goto('file://' + page1);
  await page.waitForFunction(() => window.mixmatchViewer && window.mixmatchViewer.drawn > 2, null, { timeout: 20000 });
  check(errors.length === 0, `no script errors (${errors.join('; ')})`);
  check(requests.length === 0, `nothing fetched from the network (${requests.join(', ')})`);
  const info = await page.evaluate(() => ({ frames: mixmatchViewer.frames, panels: mixmatchViewer.panels,
    title: document.getElementById('title').textContent }));
  check(info.frames === T && info.panels === 2 && info.title === 'shaking_hands',
    `the page holds ${info.frames} frames, ${info.panels} viewports, title "${info.title}"`);

  // Pixels of the WebGL canvas per viewport: counts and centroids of the three colours.
  const measure = () => page.evaluate(() => {
    const src = document.querySelector('#view canvas');
    const c = document.createElement('canvas');
    c.width = src.width; c.height = src.height;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0);
    const { data, width, height } = g.getImageData(0, 0, c.width, c.height);
    const colors = { leader: [59, 130, 246], real: [22, 163, 74], generated: [249, 115, 22] };
    const half = Math.floor(width / 2), out = [{}, {}];
    for (const k of [0, 1]) for (const n in colors) out[k][n] = { n: 0, x: 0, y: 0 };
    for (let y = 0; y < height; ++y) for (let x = 0; x < width; ++x) {
      const i = 4 * (y * width + x), r = data[i], gg = data[i + 1], b = data[i + 2];
      for (const [n, [cr, cg, cb]] of Object.entries(colors)) {
        // Lit surfaces shade the colour: same hue, brightness within a factor of 2.
        const s = (r + gg + b) / (cr + cg + cb);
        if (s > 0.35 && s < 1.6 && Math.abs(r - cr * s) < 30 && Math.abs(gg - cg * s) < 30 && Math.abs(b - cb * s) < 30) {
          const o = out[x < half ? 0 : 1][n]; ++o.n; o.x += x; o.y += y;
        }
      }
    }
    for (const k of [0, 1]) for (const n in colors) { const o = out[k][n]; if (o.n) { o.x /= o.n; o.y /= o.n; } }
    return out;
  });
  await page.evaluate(() => mixmatchViewer.setFrame(0));
  const first = await measure();
  check(first[0].leader.n > 200 && first[1].leader.n > 200,
    `the leader is drawn in both viewports (${first[0].leader.n}, ${first[1].leader.n} pixels)`);
  check(first[0].real.n > 200 && first[0].generated.n < 20,
    `viewport 1 shows the real follower only (${first[0].real.n} green, ${first[0].generated.n} orange pixels)`);
  check(first[1].generated.n > 200 && first[1].real.n < 20,
    `viewport 2 shows the generated follower only (${first[1].generated.n} orange, ${first[1].real.n} green pixels)`);
  await page.evaluate(t => mixmatchViewer.setFrame(t), T - 1);
  const last = await measure();
  const moved = Math.hypot(last[1].generated.x - first[1].generated.x, last[1].generated.y - first[1].generated.y);
  const still = Math.hypot(last[1].leader.x - first[1].leader.x, last[1].leader.y - first[1].leader.y);
  check(moved > 3 && still < 1,
    `scrubbing to the last frame moves the follower (centroid ${moved.toFixed(1)} px) and not the leader (${still.toFixed(2)} px)`);
  const counter = await page.textContent('#counter');
  check(counter === `frame ${T}/${T}`, `the counter says "${counter}"`);
  if (shotPath) await page.screenshot({ path: shotPath });

  // Each follower downloads as a BVH (rigs out).
  const downloads = await page.evaluate(async () => Promise.all([...document.querySelectorAll('a.download')].map(
    async (a) => ({ name: a.download, text: await (await fetch(a.href)).text() }))));
  check(downloads.length === 2 && downloads.every((d) => d.text.startsWith('HIERARCHY\nROOT TORSO')),
    `each follower downloads as BVH (${downloads.map((d) => d.name).join(', ')})`);
  await page.evaluate(() => { mixmatchViewer.setFrame(0); mixmatchViewer.play(); });
  await page.waitForTimeout(700);
  const playing = await page.evaluate(() => ({ f: mixmatchViewer.frame, p: mixmatchViewer.playing }));
  check(playing.p && playing.f >= 3, `playing advances the frames (frame ${playing.f} after 0.7 s at 15 fps)`);
  await page.click('#play');
  const paused = await page.evaluate(() => mixmatchViewer.frame);
  await page.waitForTimeout(300);
  check(await page.evaluate(() => !mixmatchViewer.playing) && paused === await page.evaluate(() => mixmatchViewer.frame),
    'the pause button stops playback');
} finally {
  await browser.close();
  rmSync(dir, { recursive: true, force: true });
}
finish();
