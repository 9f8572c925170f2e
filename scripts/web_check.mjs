// Loads the web build in headless Chromium (playwright-core, software WebGL), waits until the
// app has drawn, takes a screenshot, clicks the "Demo world" button, waits until the demo world
// and its simulation have run in the page, and takes a second screenshot. Exits non-zero when
// the page panics, logs an error, or a step does not finish in time. With a GEOTIFF, it then
// drops that file on the page (as a user dragging it from the desktop), waits until it is read
// from bytes and its crowns are computed, opens the Overhead tab and takes a third screenshot.
// With RUN_DIR (a track folder of `canopus demo`), it drops that folder's track.csv and
// submaps.csv, waits until the run is read and its submaps added, and takes a fourth screenshot
// (the Simulation view playing it).
//
//   node web_check.mjs URL OUT_DIR [GEOTIFF]
// Env: PW_DIR (folder where playwright-core is installed), CHROMIUM (default /usr/bin/chromium),
// RUN_DIR.

import { createRequire } from 'node:module';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { basename, join } from 'node:path';

const require = createRequire(join(process.env.PW_DIR || '.', 'node_modules', 'x.js'));
const { chromium } = require('playwright-core');

const [url, outDir, geotiff] = process.argv.slice(2);
const STEP_TIMEOUT_MS = 300_000;
const VIEWPORT = { width: 1280, height: 800 };
// Centre of the "Demo world" button in the top bar at VIEWPORT (the app's layout is fixed by
// egui's default style and fonts); the check fails loudly if the click misses.
const DEMO_BUTTON = { x: Number(process.env.DEMO_X || 0), y: Number(process.env.DEMO_Y || 0) };
const OVERHEAD_TAB = { x: Number(process.env.OVERHEAD_X || 0), y: Number(process.env.OVERHEAD_Y || 0) };
// Software GL in headless Chromium: SwiftShader through ANGLE.
const FLAGS = ['--headless', '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  '--ignore-gpu-blocklist', '--disable-quic', '--no-first-run', '--disable-background-networking',
  '--disable-component-update', '--disable-sync'];

const log = [];
const problems = [];
let t0 = Date.now();
const secs = () => ((Date.now() - t0) / 1000).toFixed(1);

/** Resolves when a console line containing `text` appears (or rejects after the timeout). */
function waitForLog(text) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => { clearInterval(poll); reject(new Error(`no console line with '${text}' in ${STEP_TIMEOUT_MS} ms`)); }, STEP_TIMEOUT_MS);
    const poll = setInterval(() => {
      const hit = log.find((l) => l.includes(text));
      if (hit) { clearTimeout(timer); clearInterval(poll); resolve(hit); }
      if (problems.length) { clearTimeout(timer); clearInterval(poll); reject(new Error(problems.join('\n'))); }
    }, 100);
  });
}

/** Drops the file at `path` on the canvas, as a user dragging it from the desktop would. */
async function dropFile(page, path, type = 'image/tiff') {
  const b64 = readFileSync(path).toString('base64');
  await page.evaluate(([name, data, type]) => {
    const bytes = Uint8Array.from(atob(data), (c) => c.charCodeAt(0));
    const dt = new DataTransfer();
    dt.items.add(new File([bytes], name, { type }));
    const canvas = document.getElementById('canopus_canvas');
    for (const type of ['dragenter', 'dragover', 'drop']) {
      canvas.dispatchEvent(new DragEvent(type, { dataTransfer: dt, bubbles: true, cancelable: true }));
    }
  }, [basename(path), b64, type]);
}

const profile = mkdtempSync(join(tmpdir(), 'canopus-chromium-'));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: FLAGS,
  viewport: VIEWPORT,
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
  await page.goto(url);
  await waitForLog('canopus: app started');
  await page.waitForFunction(() => !document.getElementById('loading_text'), null, { timeout: STEP_TIMEOUT_MS });
  const gl = await page.evaluate(() => {
    const c = document.createElement('canvas').getContext('webgl2');
    const d = c && c.getExtension('WEBGL_debug_renderer_info');
    return d ? c.getParameter(d.UNMASKED_RENDERER_WEBGL) : String(!!c);
  });
  console.log(`web_check: app running ${secs()} s after load (WebGL2 renderer: ${gl})`);
  await page.waitForTimeout(2000);
  await page.screenshot({ path: join(outDir, 'web_start.png') });
  if (DEMO_BUTTON.x > 0) {
    t0 = Date.now();
    await page.mouse.click(DEMO_BUTTON.x, DEMO_BUTTON.y);
    try {
      await waitForLog('canopus: world done');
    } catch (e) {
      throw new Error(`clicking (${DEMO_BUTTON.x}, ${DEMO_BUTTON.y}) did not start the demo world (has the top bar moved? see web_start.png): ${e.message}`);
    }
    console.log(`web_check: demo world generated ${secs()} s after the click`);
    const sim = await waitForLog('canopus: simulate done');
    console.log(`web_check: simulation done ${secs()} s after the click: ${sim}`);
    await page.waitForTimeout(2000);
    await page.screenshot({ path: join(outDir, 'web_demo.png') });
  }
  if (geotiff) {
    t0 = Date.now();
    await dropFile(page, geotiff);
    await waitForLog(`opened ${basename(geotiff)} as orthophoto`);
    await waitForLog('canopus: read raster done');
    console.log(`web_check: dropped ${basename(geotiff)} read ${secs()} s after the drop`);
    const crowns = await waitForLog('canopus: crowns done');
    console.log(`web_check: its crowns done ${secs()} s after the drop: ${crowns}`);
    if (OVERHEAD_TAB.x > 0) await page.mouse.click(OVERHEAD_TAB.x, OVERHEAD_TAB.y);
    await page.waitForTimeout(3000);
    await page.screenshot({ path: join(outDir, 'web_drop.png') });
  }
  if (process.env.RUN_DIR) {
    t0 = Date.now();
    await dropFile(page, join(process.env.RUN_DIR, 'track.csv'), 'text/csv');
    await waitForLog('opened track.csv as run');
    await waitForLog('canopus: read run done');
    await dropFile(page, join(process.env.RUN_DIR, 'submaps.csv'), 'text/csv');
    await waitForLog('opened submaps.csv as run submaps');
    console.log(`web_check: the run in ${process.env.RUN_DIR} read ${secs()} s after the drop`);
    await page.waitForTimeout(3000);
    await page.screenshot({ path: join(outDir, 'web_run.png') });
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
