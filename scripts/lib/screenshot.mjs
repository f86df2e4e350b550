// A PNG of a viewer page (`mixmatch render --out x.html`) in headless chromium, driven by
// playwright-core from viz/web/node_modules: the page at the given frame (default the middle).
//
//   node scripts/lib/screenshot.mjs PAGE.html OUT.png [WIDTHxHEIGHT] [FRAME]
// Exit 0 written, 1 failed, 77 no chromium or no playwright-core.
import { resolve } from 'node:path';

import { chromiumOrSkip } from '../../tests/web/harness.mjs';

const [page, out, size = '1100x420', frameArg] = process.argv.slice(2);
if (!page || !out) { console.error('usage: screenshot.mjs PAGE.html OUT.png [WxH] [FRAME]'); process.exit(1); }
const [width, height] = size.split('x').map(Number);
const browser = await chromiumOrSkip()();
try {
  const tab = await browser.newPage({ viewport: { width, height } });
  const errors = [];
  tab.on('pageerror', (e) => errors.push(String(e)));
  await tab.goto('file://' + resolve(page));
  await tab.waitForFunction(() => window.mixmatchViewer && window.mixmatchViewer.drawn > 2, null,
    { timeout: 20000 });
  const frames = await tab.evaluate(() => mixmatchViewer.frames);
  const frame = frameArg !== undefined ? Number(frameArg) : Math.floor(frames / 2);
  await tab.evaluate((f) => mixmatchViewer.setFrame(f), frame);
  await tab.waitForTimeout(200);
  if (errors.length) throw new Error(`script errors on the page: ${errors.join('; ')}`);
  await tab.screenshot({ path: out });
  console.log(`wrote ${out} (frame ${frame + 1}/${frames}, ${width}x${height})`);
} catch (e) {
  console.error(`screenshot of ${page} failed: ${e.message}`);
  process.exitCode = 1;
} finally {
  await browser.close();
}
