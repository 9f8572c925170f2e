// Screenshot of the Rerun web viewer: node rerun_screenshot.mjs URL OUT.png [WAIT_S]
// Drives /usr/bin/chromium (or $CHROMIUM) headless through playwright-core, found in
// $NODE_DIR/node_modules (scripts/rerun_screenshot.sh installs it there).
import { createRequire } from 'node:module';

const require = createRequire((process.env.NODE_DIR || '/tmp/canopus-playwright') + '/');
const { chromium } = require('playwright-core');

const [url, out, waitS = '30'] = process.argv.slice(2);
if (!url || !out) {
  console.error('usage: node rerun_screenshot.mjs URL OUT.png [WAIT_S]');
  process.exit(2);
}
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  args: [
    '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  ],
});
const page = await browser.newPage({ viewport: { width: 1600, height: 900 } });
page.on('console', (m) => { if (m.type() === 'error') console.error('viewer:', m.text()); });
await page.goto(url);
await page.waitForTimeout(Number(waitS) * 1000);
await page.screenshot({ path: out });
await browser.close();
console.log(`wrote ${out}`);
