// The web page in a real browser (docs/web.md): headless Chromium (Debian's, driven by
// puppeteer-core) opens the site scripts/web.sh built, served here on 127.0.0.1, and checks
//  - WebGPU (SwiftShader) and the CPU backend in the page (?backend=cpu): rfa.vtu at rest
//    (16 ensembles) is the picture `pbvr render --backend cpu` makes of saveScene() on >= 99 %
//    of pixels within 2/255;
//  - a left-drag on the canvas moves the camera (the picture changes, and still matches);
//  - with WebGPU switched off in the browser, the page falls back to the CPU: the same comparison;
//  - a broken file gives an error in status() and the page, and a good file loads after it;
//  - a .pvd series loads with its members; an ImageData (.vti) loads and matches pbvr render.
// Usage: node browser.mjs SITE_DIR DATASETS_DIR PBVR_BINARY OUT_DIR
import puppeteer from 'puppeteer-core';
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';

const [site, datasets, pbvr, outDir] = process.argv.slice(2);
if (!site || !datasets || !pbvr || !outDir) {
  console.error('usage: node browser.mjs SITE_DIR DATASETS_DIR PBVR_BINARY OUT_DIR');
  process.exit(2);
}
fs.mkdirSync(outDir, { recursive: true });
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const SIZE = '360x240';

// A static server: the site at /, the shared datasets at /data/, a broken file and a series
// of our own at /test/.
const testFiles = {
  'broken.vtu': Buffer.from('<VTKFile type="UnstructuredGrid"><UnstructuredGrid><Piece NumberOfPoints="4"'),
  'blob.vti': Buffer.from(imageData()),
};
// A small ImageData (.vti, ASCII) of a Gaussian blob: 9 x 8 x 7 points, uneven spacing and an
// origin off zero; the CLI renders the same file, written beside the pictures.
function imageData() {
  const [nx, ny, nz] = [9, 8, 7], sp = [0.5, 0.4, 0.3], org = [1, -2, 0.5];
  const v = [];
  for (let k = 0; k < nz; k++) for (let j = 0; j < ny; j++) for (let i = 0; i < nx; i++) {
    const d = [(i - 4) / 4, (j - 3.5) / 3.5, (k - 3) / 3];
    v.push(Math.exp(-2 * (d[0] ** 2 + d[1] ** 2 + d[2] ** 2)).toFixed(6));
  }
  const ext = `0 ${nx - 1} 0 ${ny - 1} 0 ${nz - 1}`;
  return `<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">
<ImageData WholeExtent="${ext}" Origin="${org.join(' ')}" Spacing="${sp.join(' ')}">
<Piece Extent="${ext}"><PointData Scalars="density">
<DataArray type="Float32" Name="density" format="ascii">${v.join(' ')}</DataArray>
</PointData><CellData></CellData></Piece></ImageData></VTKFile>
`;
}
fs.writeFileSync(path.join(outDir, 'blob.vti'), testFiles['blob.vti']);
// The repository's LZMA-compressed meshes (made by VTK through PyVista; run from the
// repository root, as scripts/test.sh does), served at /lzma/.
const lzmaDir = path.resolve('crates/pbvr-core/tests/data/pyvista');
const types = { '.html': 'text/html', '.js': 'text/javascript', '.wasm': 'application/wasm', '.json': 'application/json' };
const server = http.createServer((req, res) => {
  const url = decodeURIComponent(new URL(req.url, 'http://x').pathname);
  let file = null;
  if (url.startsWith('/test/')) {
    const name = url.slice(6);
    if (testFiles[name]) { res.writeHead(200); res.end(testFiles[name]); return; }
  } else if (url.startsWith('/data/')) {
    file = path.join(datasets, url.slice(6));
  } else if (url.startsWith('/lzma/')) {
    file = path.join(lzmaDir, url.slice(6));
  } else {
    file = path.join(site, url === '/' ? 'index.html' : url.slice(1));
  }
  if (!file || !fs.existsSync(file) || !fs.statSync(file).isFile()) { res.writeHead(404); res.end('not found'); return; }
  res.writeHead(200, { 'Content-Type': types[path.extname(file)] || 'application/octet-stream' });
  fs.createReadStream(file).pipe(res);
});
await new Promise((r) => server.listen(0, '127.0.0.1', r));
const base = `http://127.0.0.1:${server.address().port}`;

const BASE_ARGS = ['--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--no-first-run', '--window-size=1280,800'];
const WEBGPU_ARGS = ['--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=native'];

let failures = 0;
const check = (ok, what) => {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures++;
};

async function open(args, query) {
  const browser = await puppeteer.launch({ executablePath: CHROMIUM, headless: true, args: [...BASE_ARGS, ...args],
    protocolTimeout: 600000 });
  const page = await browser.newPage();
  await page.setViewport({ width: 1280, height: 800 });
  page.on('console', (m) => { if (m.type() === 'error') console.log(`  [page] ${m.text()}`); });
  page.on('pageerror', (e) => console.log(`  [page error] ${e.message}`));
  await page.goto(`${base}/?${query}`);
  await page.waitForFunction(() => window.pbvr && window.pbvr.status, { timeout: 300000 });
  return { browser, page };
}

async function status(page) {
  return page.evaluate(() => window.pbvr.status());
}

// Waits until the view rests at 16 ensembles, with at least `after` frames drawn.
async function atRest(page, after = 0, what = '') {
  const t0 = Date.now();
  for (;;) {
    const s = await status(page);
    if (s.error) return s;
    if (s.frames > after && s.ensembles_at_rest >= 16) return s;
    if (Date.now() - t0 > 600000) throw new Error(`${what}: not at rest after 10 min: ${JSON.stringify(s)}`);
    await new Promise((r) => setTimeout(r, 250));
  }
}

async function picture(page, file) {
  const bytes = await page.evaluate(async () => Array.from(await window.pbvr.picture()));
  fs.writeFileSync(file, Buffer.from(bytes));
}

function compare(a, b) {
  return JSON.parse(execFileSync(pbvr, ['compare', a, b, '--json'], { encoding: 'utf8' }));
}

// The page's picture against `pbvr render --backend cpu` of its saved scene.
async function matchesRender(page, name) {
  const shot = path.join(outDir, `${name}.png`);
  await picture(page, shot);
  const sceneText = await page.evaluate(() => window.pbvr.saveScene());
  const scene = JSON.parse(sceneText);
  const mesh = scene.mesh;
  scene.mesh = mesh.startsWith('lzma/') ? path.join(lzmaDir, mesh.slice(5))
    : mesh.startsWith('test/') ? path.resolve(outDir, mesh.slice(5))
    : path.resolve(datasets, mesh.replace(/^data\//, ''));
  const sceneFile = path.join(outDir, `${name}.json`);
  fs.writeFileSync(sceneFile, JSON.stringify(scene, null, 1));
  const ref = path.join(outDir, `${name}_render.png`);
  execFileSync(pbvr, ['render', sceneFile, '-o', ref, '--backend', 'cpu'], { stdio: 'inherit' });
  const c = compare(shot, ref);
  check(scene.image && `${scene.image.width ?? scene.image[0]}` !== '', `${name}: the scene has its image size`);
  check(c.within_2 >= 0.99, `${name}: ${(100 * c.within_2).toFixed(3)} % of pixels within 2/255 of pbvr render (psnr ${c.psnr})`);
  return { shot, c };
}

const rfa = `mesh=data/rfa.vtu&size=${SIZE}`;

// 1. WebGPU (SwiftShader): the GPU backend draws, the window (WebGL) shows each picture read
//    back; at rest it is `pbvr render --backend cpu` of the saved scene.
{
  const { browser, page } = await open(WEBGPU_ARGS, rfa);
  const s = await atRest(page, 0, 'webgpu');
  console.log('  status', JSON.stringify(s));
  check(s.backend === 'webgpu', `webgpu: status().backend is "webgpu" (adapter ${s.adapter})`);
  check(s.error === null, `webgpu: no error (${s.error})`);
  await matchesRender(page, 'webgpu_rfa');
  await page.screenshot({ path: path.join(outDir, 'page_webgpu.png') });
  await browser.close();
}

// 2. The CPU backend, asked for: the picture, a drag, a broken file then a good one, a series.
{
  const { browser, page } = await open(WEBGPU_ARGS, `${rfa}&backend=cpu`);
  const s = await atRest(page, 0, 'cpu');
  console.log('  status', JSON.stringify(s));
  check(s.backend === 'cpu', '?backend=cpu: status().backend is "cpu"');
  check(s.error === null, '?backend=cpu: no error');
  await matchesRender(page, 'cpu_rfa');
  const camera0 = JSON.parse(await page.evaluate(() => window.pbvr.saveScene())).camera;
  await page.screenshot({ path: path.join(outDir, 'page.png') });
  // A left-drag on the picture rotates.
  const box = await (await page.$('canvas')).boundingBox();
  const x = box.x + box.width * 0.65, y = box.y + box.height * 0.5;
  await page.mouse.move(x, y);
  await page.mouse.down({ button: 'left' });
  for (let i = 1; i <= 10; i++) await page.mouse.move(x + 12 * i, y + 3 * i);
  await page.mouse.up({ button: 'left' });
  const s2 = await atRest(page, s.frames, 'cpu after drag');
  const camera1 = JSON.parse(await page.evaluate(() => window.pbvr.saveScene())).camera;
  check(s2.frames > s.frames && JSON.stringify(camera0.position) !== JSON.stringify(camera1.position),
    `a drag moves the camera (${JSON.stringify(camera0.position)} -> ${JSON.stringify(camera1.position)})`);
  // The picture after the drag is the new scene's (a moved camera changes the picture).
  await matchesRender(page, 'cpu_rfa_dragged');
  // A colour-map preset changes the colours only: the same particles (the new scene renders to
  // the new picture), another picture.
  const before = path.join(outDir, 'cpu_rfa_before_cmap.png');
  await picture(page, before);
  const sc0 = await status(page);
  check(await page.evaluate(() => window.pbvr.setColorMap('Inferno')), 'setColorMap knows Inferno');
  await atRest(page, sc0.frames, 'after the colour map');
  const { shot: recoloured } = await matchesRender(page, 'cpu_rfa_inferno');
  const dc = compare(before, recoloured);
  check(dc.within_2 < 0.9, `the colour map changed the picture (${(100 * dc.within_2).toFixed(1)} % unchanged)`);
  // A broken file: an error in the page, then a good file loads.
  const broken = await page.evaluate(async () => { try { await window.pbvr.loadUrl('test/broken.vtu'); return null; } catch (e) { return String(e); } });
  const sb = await status(page);
  check(broken !== null && sb.error !== null, `broken file: loadUrl rejects and status().error says so (${sb.error})`);
  const good = await page.evaluate(async () => { try { await window.pbvr.loadUrl('data/rfa.vtu'); return null; } catch (e) { return String(e); } });
  const sg = await atRest(page, sb.frames, 'after the broken file');
  check(good === null && sg.error === null && sg.frames > sb.frames, 'after the broken file, loadUrl of a good file draws it');
  // A series: loadUrl of a .pvd fetches its members.
  const series = await page.evaluate(async () => { try { await window.pbvr.loadUrl('data/fixtures/cube_series.pvd'); return null; } catch (e) { return String(e); } });
  const ss = await atRest(page, sg.frames, 'series');
  check(series === null && ss.error === null, `a .pvd series loads with its members (${series})`);
  // Its steps load one a frame; switching to the last draws that step.
  const t0 = Date.now();
  while ((await page.evaluate(() => window.pbvr.volumes())) < 3 && Date.now() - t0 < 60000) await new Promise((r) => setTimeout(r, 100));
  check((await page.evaluate(() => window.pbvr.volumes())) === 3, 'the series has its 3 steps');
  const sv = await status(page);
  check(await page.evaluate(() => window.pbvr.showVolume(2)), 'showVolume(2) switches the step');
  await atRest(page, sv.frames, 'series step 2');
  const stepScene = JSON.parse(await page.evaluate(() => window.pbvr.saveScene()));
  check(stepScene.mesh.endsWith('cube_series_002.vtu'), `the saved scene names the step shown (${stepScene.mesh})`);
  await matchesRender(page, 'series_step2');
  // LZMA (liblzma built for wasm32): VTK's compressor, 32- and 64-bit headers, inline and
  // appended; each at rest is `pbvr render` of its scene.
  check(fs.existsSync(lzmaDir), `the LZMA meshes are at ${lzmaDir} (run from the repository root)`);
  for (const f of ['delaunay_vtk_lzma_h32_inline.vtu', 'delaunay_vtk_lzma_h64_appended.vtu']) {
    const s0 = await status(page);
    const r = await page.evaluate(async (u) => { try { await window.pbvr.loadUrl(u); return null; } catch (e) { return String(e); } },
      `lzma/${f}`);
    check(r === null, `loads ${f}${r ? ': ' + r : ''}`);
    if (r === null) {
      await atRest(page, s0.frames, f);
      await matchesRender(page, f.replace('.vtu', ''));
    }
  }
  // A structured grid (ImageData, .vti): its voxels as the desktop splits them.
  {
    const s0 = await status(page);
    const r = await page.evaluate(async () => { try { await window.pbvr.loadUrl('test/blob.vti'); return null; } catch (e) { return String(e); } });
    check(r === null, `loads blob.vti${r ? ': ' + r : ''}`);
    if (r === null) {
      await atRest(page, s0.frames, 'blob.vti');
      await matchesRender(page, 'blob_vti');
    }
  }
  // Every other encoding and format the desktop reads.
  for (const f of ['cube_tet_ascii.vtu', 'cube_tet_binary_header64.vtu', 'cube_tet_appended_raw.vtu',
    'cube_tet_appended_base64.vtu', 'cube_tet_zlib.vtu', 'cube_tet_float32_appended_zlib_header64_int32.vtu',
    'cube_tet_legacy42_binary.vtk', 'cube_tet_legacy51_ascii.vtk', 'cube_tet_msh22_ascii.msh', 'ball_tet10.vtu',
    'mixed_cells.vtu']) {
    const r = await page.evaluate(async (u) => { try { await window.pbvr.loadUrl(u); return null; } catch (e) { return String(e); } },
      `data/fixtures/${f}`);
    check(r === null, `loads ${f}${r ? ': ' + r : ''}`);
  }
  await browser.close();
}

// 3. WebGPU switched off in the browser: the page falls back to the CPU by itself.
{
  const { browser, page } = await open(['--disable-features=WebGPU'], rfa);
  const s = await atRest(page, 0, 'no webgpu');
  console.log('  status', JSON.stringify(s));
  check(s.backend === 'cpu', `WebGPU off: status().backend is "cpu" (${s.adapter})`);
  await matchesRender(page, 'nowebgpu_rfa');
  await browser.close();
}

server.close();
console.log(failures === 0 ? 'browser tests: all passed' : `browser tests: ${failures} failed`);
process.exit(failures === 0 ? 0 : 1);
