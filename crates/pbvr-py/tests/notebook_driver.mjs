// Drives a notebook in JupyterLab from headless Chromium for test_notebook_e2e.py: opens
// NOTEBOOK_URL (JupyterLab started with --expose-app-in-browser), runs the first cell (it shows
// a pbvr.show widget), waits until the widget has sent a picture at rest with at least
// ENSEMBLES ensembles, screenshots the widget into OUT_DIR/widget.png, runs the second cell
// (it saves the picture and scene into OUT_DIR and sets a new scene from Python; it writes
// OUT_DIR/done1), waits for the new view's picture at rest, runs the third (it saves that
// picture and scene; OUT_DIR/done2). Fails fast on a traceback in a cell or the widget's error.
// Prints one JSON line: {ok, ms_to_first_picture, ms_to_rest, widget: {dataset}}.
// Usage: node notebook_driver.mjs NOTEBOOK_URL OUT_DIR ENSEMBLES [webgpu|nowebgpu]
import puppeteer from 'puppeteer-core';
import fs from 'node:fs';
import path from 'node:path';

const [url, outDir, ensemblesArg, gpuArg] = process.argv.slice(2);
if (!url || !outDir || !ensemblesArg) {
  console.error('usage: node notebook_driver.mjs NOTEBOOK_URL OUT_DIR ENSEMBLES [webgpu|nowebgpu]');
  process.exit(2);
}
const ENSEMBLES = Number(ensemblesArg);
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const ARGS = ['--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--no-first-run', '--window-size=1280,1000'];
const WEBGPU = ['--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=native'];
const NO_WEBGPU = ['--disable-features=WebGPU'];
const TIMEOUT = 300000;

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const browser = await puppeteer.launch({
  executablePath: CHROMIUM, headless: true, protocolTimeout: TIMEOUT,
  args: [...ARGS, ...(gpuArg === 'nowebgpu' ? NO_WEBGPU : WEBGPU)],
});
let result = { ok: false };
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1280, height: 1000 });
  page.on('console', (m) => { if (m.type() === 'error') console.error(`[page] ${m.text()}`); });
  page.on('pageerror', (e) => console.error(`[page error] ${e.message}`));
  await page.goto(url, { timeout: TIMEOUT });
  // The notebook open, its kernel idle.
  // The notebook the address names (a restored workspace may open others too).
  const file = decodeURIComponent(new URL(url).pathname.split('/tree/')[1]);
  const FIND = `(() => { const app = window.jupyterapp; if (!app) return null;
    for (const w of app.shell.widgets('main')) if (w.context && w.context.path === ${JSON.stringify(file)}) return w;
    return null; })()`;
  await page.waitForFunction((find) => {
    const nb = eval(find);
    const k = nb && nb.sessionContext && nb.sessionContext.session && nb.sessionContext.session.kernel;
    return nb && nb.content && nb.content.widgets && nb.content.widgets.length >= 3 && k && k.status === 'idle';
  }, { timeout: TIMEOUT, polling: 250 }, FIND);
  const run = (i) => page.evaluate(async (find, i) => {
    const app = window.jupyterapp;
    const nb = eval(find);
    app.shell.activateById(nb.id);
    nb.content.activeCellIndex = i;
    await app.commands.execute('notebook:run-cell');
  }, FIND, i);
  const ERR = '[data-mime-type="application/vnd.jupyter.error"], [data-mime-type="application/vnd.jupyter.stderr"]';
  const waitFile = async (name, cell) => {
    const file = path.join(outDir, name);
    const t1 = Date.now();
    while (!fs.existsSync(file)) {
      const failed = await page.evaluate((err, i) => {
        const e = document.querySelectorAll('.jp-Cell')[i]?.querySelector(err);
        return e ? e.textContent : null;
      }, ERR, cell);
      if (failed) throw new Error(`cell ${cell} failed: ` + failed.slice(0, 3000));
      if (Date.now() - t1 > 120000) throw new Error(`cell ${cell} did not write ${file}`);
      await sleep(250);
    }
  };
  // A picture at rest with ENSEMBLES ensembles, sent after the last scene set from Python.
  const atRest = () => page.waitForFunction((n) => {
    const w = document.querySelector('.pbvr-widget');
    if (!w) return false;
    if (w.dataset.error) return true;
    const d = w.dataset;
    return Number(d.pictures || 0) > Number(d.applied || 0) && Number(d.ensembles) >= n;
  }, { timeout: TIMEOUT, polling: 250 }, ENSEMBLES);
  const t0 = Date.now();
  await run(0);
  // A picture, or an error: a traceback in the cell's output, or the widget's own.
  await page.waitForFunction((err) => document.querySelector('.pbvr-widget[data-pictures], .pbvr-widget[data-error]')
    || document.querySelector(err), { timeout: TIMEOUT, polling: 250 }, ERR);
  const failed = await page.evaluate((err) => {
    const e = document.querySelector(err);
    const w = document.querySelector('.pbvr-widget');
    return (e && e.textContent) || (w && w.dataset.error) || null;
  }, ERR);
  if (failed) throw new Error('the first cell failed: ' + failed.slice(0, 3000));
  const tFirst = Date.now() - t0;
  await atRest();
  const tRest = Date.now() - t0;
  // Let the last picture message reach the kernel before the next cell runs.
  await sleep(1000);
  const widget = await page.$('.pbvr-widget');
  await widget.screenshot({ path: path.join(outDir, 'widget.png') });
  // Cell 1 saves the first picture and scene and sets a new scene from Python.
  await run(1);
  await waitFile('done1', 1);
  await page.waitForFunction(() => document.querySelector('.pbvr-widget[data-applied]'), { timeout: 60000 });
  await atRest();
  await sleep(1000);
  const dataset = await page.evaluate(() => ({ ...document.querySelector('.pbvr-widget').dataset }));
  // Cell 2 saves the picture and scene of the new view.
  await run(2);
  await waitFile('done2', 2);
  result = { ok: !dataset.error, ms_to_first_picture: tFirst, ms_to_rest: tRest, widget: dataset };
} catch (e) {
  result = { ok: false, error: String(e && e.stack ? e.stack : e) };
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
process.exit(result.ok ? 0 : 1);
