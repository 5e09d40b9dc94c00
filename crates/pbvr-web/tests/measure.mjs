// Measures the web page (docs/web.md, BENCHMARKS.md): the first mesh's load, the frame time
// over an orbit (pbvr.orbit: 1.5 degrees a frame) against the frame budget, and the time to 16
// ensembles at rest, in headless Chromium (WebGPU on SwiftShader, or ?backend=cpu).
// Usage: node measure.mjs SITE_DIR DATASETS_DIR MESH [webgpu|cpu] [FRAMES] [BUDGET_MS]
// Prints one JSON object.
import puppeteer from 'puppeteer-core';
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';

const [site, datasets, mesh, backend = 'webgpu', framesArg = '120', budgetArg] = process.argv.slice(2);
if (!site || !datasets || !mesh) {
  console.error('usage: node measure.mjs SITE_DIR DATASETS_DIR MESH [webgpu|cpu] [FRAMES] [BUDGET_MS]');
  process.exit(2);
}
const FRAMES = Number(framesArg);
const types = { '.html': 'text/html', '.js': 'text/javascript', '.wasm': 'application/wasm' };
const server = http.createServer((req, res) => {
  const url = decodeURIComponent(new URL(req.url, 'http://x').pathname);
  const file = url.startsWith('/data/') ? path.join(datasets, url.slice(6)) : path.join(site, url === '/' ? 'index.html' : url.slice(1));
  if (!fs.existsSync(file) || !fs.statSync(file).isFile()) { res.writeHead(404); res.end(); return; }
  res.writeHead(200, { 'Content-Type': types[path.extname(file)] || 'application/octet-stream' });
  fs.createReadStream(file).pipe(res);
});
await new Promise((r) => server.listen(0, '127.0.0.1', r));
const browser = await puppeteer.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true,
  protocolTimeout: 900000,
  args: ['--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run',
    '--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=native', '--window-size=1280,800'] });
const page = await browser.newPage();
await page.setViewport({ width: 1280, height: 800 });
const t0 = Date.now();
await page.goto(`http://127.0.0.1:${server.address().port}/?mesh=data/${mesh}${backend === 'cpu' ? '&backend=cpu' : ''}${budgetArg ? `&budget_ms=${budgetArg}` : ''}`);
const status = () => page.evaluate(() => window.pbvr.status());
await page.waitForFunction(() => window.pbvr && window.pbvr.status().frames > 0, { timeout: 900000, polling: 100 });
const first = await status();
const firstFrameS = (Date.now() - t0) / 1000;
// The orbit: the page's own (pbvr.orbit, as `pbvr view --orbit`), 1.5 degrees a frame.
const ms = await page.evaluate(async (n) => Array.from(await window.pbvr.orbit(1.5, n)), FRAMES);
// Where the frame controller settled over the orbit (knobs, candidates).
const settled = await status();
const tr = Date.now();
await page.waitForFunction(() => window.pbvr.status().ensembles_at_rest >= 16, { timeout: 900000, polling: 100 });
const restS = (Date.now() - tr) / 1000;
const end = await status();
const half = ms.slice(Math.floor(ms.length / 2)).sort((a, b) => a - b);
const median = half[Math.floor(half.length / 2)];
const budget = end.budget_ms;
const within = half.filter((m) => Math.abs(m - budget) <= 0.25 * budget).length / half.length;
console.log(JSON.stringify({ mesh, backend: end.backend, adapter: end.adapter, load_ms: first.load_ms,
  first_frame_s: firstFrameS, budget_ms: budget, orbit_frames: ms.length, median_ms_second_half: median,
  within_25_percent: within, knobs_after_orbit: settled.knobs, candidates_after_orbit: settled.candidates,
  rest_to_16_ensembles_s: restS, error: end.error }));
await browser.close();
server.close();
