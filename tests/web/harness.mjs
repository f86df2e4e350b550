// What the browser tests share: Debian's chromium driven by playwright-core from
// viz/web/node_modules (each test exits 77, skipped, when either is missing), WebGL through
// SwiftShader, and a pass/fail tally.
import { existsSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { createRequire } from 'node:module';

export const web = join(dirname(fileURLToPath(import.meta.url)), '..', '..', 'viz', 'web');

// playwright's chromium launcher, or exit 77 with the reason.
export function chromiumOrSkip() {
  const chromium = process.env.MIXMATCH_CHROMIUM || '/usr/bin/chromium';
  if (!existsSync(chromium)) { console.log(`SKIP: no chromium at ${chromium}`); process.exit(77); }
  let playwright;
  try {
    playwright = createRequire(join(web, 'package.json'))('playwright-core');
  } catch (e) {
    console.log('SKIP: no playwright-core in viz/web/node_modules (npm ci --prefix viz/web)');
    process.exit(77);
  }
  return () => playwright.chromium.launch({ executablePath: chromium,
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'] });
}

let failures = 0;
export function check(ok, what) {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) ++failures;
}
export function finish() {
  console.log(failures === 0 ? 'PASS' : `${failures} check(s) failed`);
  process.exit(failures === 0 ? 0 : 1);
}
