// Loads the web build in headless Chromium (playwright-core), runs the demo world, optionally
// drops a GeoTIFF on the page, and takes a screenshot after each. Exits non-zero when the page
// panics, logs an error, or a step does not finish.
//
//   node web_check.mjs URL OUT_DIR [GEOTIFF]
// Env: PW_DIR (folder where playwright-core is installed), CHROMIUM (default /usr/bin/chromium).

import { createRequire } from 'node:module';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { basename, join } from 'node:path';

const require = createRequire(join(process.env.PW_DIR || '.', 'node_modules', 'x.js'));
const { chromium } = require('playwright-core');

const [url, outDir, geotiff] = process.argv.slice(2);
const STEP_TIMEOUT_MS = 180_000;
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync'];

const log = [];
const problems = [];
let t0 = Date.now();
const secs = () => ((Date.now() - t0) / 1000).toFixed(1);

/** Resolves when a console line containing `text` appears (or rejects after the timeout). */
function waitForLog(text) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`no console line with '${text}' in ${STEP_TIMEOUT_MS} ms`)), STEP_TIMEOUT_MS);
    const poll = setInterval(() => {
      const hit = log.find((l) => l.includes(text));
      if (hit) { clearTimeout(timer); clearInterval(poll); resolve(hit); }
      if (problems.length) { clearTimeout(timer); clearInterval(poll); reject(new Error(problems.join('\n'))); }
    }, 100);
  });
}

/** Drops the file at `path` on the canvas, as a user dragging it from the desktop would. */
async function dropFile(page, path) {
  const b64 = readFileSync(path).toString('base64');
  await page.evaluate(([name, data]) => {
    const bytes = Uint8Array.from(atob(data), (c) => c.charCodeAt(0));
    const dt = new DataTransfer();
    dt.items.add(new File([bytes], name, { type: 'image/tiff' }));
    const canvas = document.getElementById('canopus_canvas');
    for (const type of ['dragenter', 'dragover', 'drop']) {
      canvas.dispatchEvent(new DragEvent(type, { dataTransfer: dt, bubbles: true, cancelable: true }));
    }
  }, [basename(path), b64]);
}

const profile = mkdtempSync(join(tmpdir(), 'canopus-chromium-'));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: FLAGS,
  viewport: { width: 1100, height: 760 },
});
let code = 0;
try {
  const page = context.pages()[0] || (await context.newPage());
  page.on('console', (m) => {
    const line = `[${m.type()}] ${m.text()}`;
    log.push(line);
    if (/panicked|RuntimeError|unreachable/.test(line) || m.type() === 'error') problems.push(line);
  });
  page.on('pageerror', (e) => problems.push(`[pageerror] ${e.message}`));
  t0 = Date.now();
  await page.goto(`${url}#demo`);
  const done = await waitForLog('canopus demo: done');
  console.log(`web_check: demo world finished ${secs()} s after load: ${done}`);
  await page.waitForTimeout(1000);
  await page.screenshot({ path: join(outDir, 'web_demo.png') });
  if (geotiff) {
    t0 = Date.now();
    await dropFile(page, geotiff);
    const opened = await waitForLog(`canopus demo: done: ${basename(geotiff)}`);
    console.log(`web_check: dropped ${basename(geotiff)} finished in ${secs()} s: ${opened}`);
    await page.waitForTimeout(1000);
    await page.screenshot({ path: join(outDir, 'web_drop.png') });
  }
  if (problems.length) throw new Error(problems.join('\n'));
} catch (e) {
  console.error(`web_check: FAILED: ${e.message}\n--- page console ---\n${log.join('\n')}`);
  code = 1;
} finally {
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
process.exit(code);
