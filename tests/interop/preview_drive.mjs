// Drive the leafusd viewer page in Debian's headless Chromium (playwright-core, executablePath /usr/bin/chromium),
// one browser for a whole list of steps, and print what happened as JSON.
//
//   node preview_drive.mjs STEPS.json
//
// STEPS.json is a list of steps, run in order; each may have a "name", under which its result is kept:
//   {"op": "goto", "url": U}              load U and wait for window.leafusd.ready (the first drawn frame);
//                                         result: {wallMs (goto to ready), state}
//   {"op": "state"}                        window.leafusd.state()
//   {"op": "frame", "n": N}                window.leafusd.setFrame(N); result: the state
//   {"op": "shot", "path": P}              a PNG of the canvas to P (the canvas's CSS size at devicePixelRatio 1)
//   {"op": "page_shot", "path": P}         a PNG of the whole page to P
//   {"op": "click", "selector": S}         click an element (a button, a checkbox); result: the state after it
//   {"op": "scrub", "value": N}            move the frame scrubber to N, as a user does (an input event)
//   {"op": "drag", "dx": X, "dy": Y}       drag the mouse across the canvas from its centre by (X, Y) px
//   {"op": "text", "selector": S}          an element's text
//   {"op": "wait", "ms": M}                wait M ms of wall clock
// Output: {"results": {name: result}, "console": [{type, text, location, step}], "errors": [...]}, where
// console holds every console warning and error, page error, failed request and HTTP error response.
// Chromium runs with the flags of /work/shared/INTEROP.md and a fresh --user-data-dir.
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { chromium } from 'playwright-core';

const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
  '--disable-component-update', '--no-first-run'];

const steps = JSON.parse(fs.readFileSync(process.argv[2], 'utf8'));
const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'leafusd-chromium-'));
const out = { results: {}, console: [], errors: [] };
let current = -1;

const context = await chromium.launchPersistentContext(userDataDir, {
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: FLAGS,
  viewport: { width: 1300, height: 760 }, deviceScaleFactor: 1,
});
try {
  const page = context.pages()[0] || await context.newPage();
  page.on('console', (m) => {
    if (m.type() === 'warning' || m.type() === 'error') {
      out.console.push({ type: m.type(), text: m.text(), location: m.location(), step: current });
    }
  });
  page.on('pageerror', (e) => out.console.push({ type: 'pageerror', text: String(e), step: current }));
  page.on('requestfailed', (r) => out.console.push({ type: 'requestfailed', text: `${r.url()}: ${r.failure()?.errorText}`,
    step: current }));
  page.on('response', (r) => {
    if (r.status() >= 400) out.console.push({ type: 'http', text: `${r.status()} ${r.url()}`, step: current });
  });
  const canvas = () => page.locator('#view');
  for (const [i, step] of steps.entries()) {
    current = i;
    let result = null;
    switch (step.op) {
      case 'goto': {
        const t0 = Date.now();
        await page.goto(step.url, { waitUntil: 'load' });
        const state = await page.evaluate(() => window.leafusd.ready.then(() => window.leafusd.state()));
        result = { wallMs: Date.now() - t0, state };
        break;
      }
      case 'state':
        result = await page.evaluate(() => window.leafusd.state());
        break;
      case 'frame':
        result = await page.evaluate((n) => window.leafusd.setFrame(n), step.n);
        break;
      case 'shot':
        await canvas().screenshot({ path: step.path, animations: 'disabled' });
        result = step.path;
        break;
      case 'page_shot':
        await page.screenshot({ path: step.path, fullPage: true });
        result = step.path;
        break;
      case 'click':
        await page.click(step.selector);
        result = await page.evaluate(() => window.leafusd.state());
        break;
      case 'scrub':
        await page.locator('#scrub').evaluate((el, v) => {
          el.value = String(v);
          el.dispatchEvent(new Event('input', { bubbles: true }));
        }, step.value);
        result = await page.evaluate(() => window.leafusd.state());
        break;
      case 'drag': {
        const box = await canvas().boundingBox();
        const [x, y] = [box.x + box.width / 2, box.y + box.height / 2];
        await page.mouse.move(x, y);
        await page.mouse.down();
        for (let k = 1; k <= 10; k++) await page.mouse.move(x + step.dx * k / 10, y + step.dy * k / 10);
        await page.mouse.up();
        result = await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => r(window.leafusd.state()))));
        break;
      }
      case 'text':
        result = await page.locator(step.selector).textContent();
        break;
      case 'wait':
        await page.waitForTimeout(step.ms);
        break;
      default:
        throw new Error(`step ${i}: unknown op ${step.op}`);
    }
    if (step.name) out.results[step.name] = result;
  }
} catch (e) {
  out.errors.push(`step ${current}: ${e.message || e}`);
} finally {
  await context.close();
  fs.rmSync(userDataDir, { recursive: true, force: true });
}
process.stdout.write(JSON.stringify(out));
process.exit(out.errors.length ? 1 : 0);
