"""End to end: ``pbvr.show`` in JupyterLab, drawn by headless Chromium (docs/python.md).

Starts JupyterLab on 127.0.0.1 (this venv's, with ``--expose-app-in-browser``), writes a
notebook whose first cell shows rfa.vtu with ``pbvr.show`` and whose second saves
``widget.picture()`` and ``widget.scene``; ``notebook_driver.mjs`` (puppeteer-core driving
Debian's Chromium with the web page's WebGPU flags: SwiftShader) runs the first cell, waits for
the widget's picture at rest (16 ensembles), then runs the second (it saves ``w.picture()`` and
``w.scene``, then sets ``w.scene`` from Python: the camera twice as far) and, once the new view
rests, the third (it saves them again). Each picture must be ``pbvr render`` of its saved scene
on >= 99 % of pixels within 2/255 — on WebGPU, on the CPU fallback (``backend="cpu"``), and for a
``.pvd`` series (every step sent: the page holds 3 volumes) — and the second scene must carry the
camera Python set. Also checked: the synced state stays under
256 KiB and the mesh's bytes are the arrays' bytes.

Needs (fails, never skips, without them): JupyterLab in this venv, ``chromium`` (or
``CHROMIUM``), ``node`` and ``npm``; puppeteer-core is installed from npm into a cache folder
(``PBVR_NODE_CACHE``, default ``~/.cache/pbvr-tests/node``) when missing. ``PBVR_CLI`` names the
``pbvr`` binary (conftest).
"""

import json
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

import pbvr

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parents[2]
DATASETS = REPO.parent / "shared" / "datasets"
RFA = DATASETS / "rfa.vtu"
SERIES = DATASETS / "fixtures" / "cube_series.pvd"
PACKAGE_JSON = REPO / "crates" / "pbvr-web" / "tests" / "package.json"


def _need(cmd, what):
    path = shutil.which(cmd)
    assert path, f"{cmd} not found: {what}"
    return path


def _chromium():
    c = os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    assert c and os.path.exists(c), "Chromium not found (apt-get install chromium, or set CHROMIUM)"
    return c


def _driver():
    """The driver script in a folder with puppeteer-core (installed from npm when missing)."""
    _need("node", "the notebook test drives the browser with Node.js (apt-get install nodejs npm)")
    cache = pathlib.Path(os.environ.get("PBVR_NODE_CACHE") or pathlib.Path.home() / ".cache" / "pbvr-tests" / "node")
    cache.mkdir(parents=True, exist_ok=True)
    if not (cache / "node_modules" / "puppeteer-core").is_dir():
        npm = _need("npm", "puppeteer-core is installed with npm (apt-get install npm)")
        shutil.copy(PACKAGE_JSON, cache / "package.json")
        subprocess.run([npm, "install", "--no-audit", "--no-fund", "--silent"], cwd=cache, check=True, timeout=600)
    shutil.copy(HERE / "notebook_driver.mjs", cache / "notebook_driver.mjs")
    return cache / "notebook_driver.mjs"


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    import jupyterlab  # noqa: F401  (fails here, not in the server, when JupyterLab is missing)

    root = tmp_path_factory.mktemp("lab")
    port = _free_port()
    token = "pbvr-e2e"
    env = dict(os.environ)
    for k, sub in (("JUPYTER_CONFIG_DIR", "config"), ("JUPYTER_RUNTIME_DIR", "runtime"),
                   ("JUPYTERLAB_WORKSPACES_DIR", "workspaces"), ("JUPYTER_DATA_DIR", "data")):
        env[k] = str(root / sub)
    # The kernel (this venv's python) draws nothing itself; keep it to one thread.
    env["RAYON_NUM_THREADS"] = "1"
    log = open(root / "lab.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "jupyterlab", "--no-browser", "--expose-app-in-browser",
         "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}", "--ServerApp.port_retries=0",
         f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root}",
         "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate", "--LabApp.news_url=",
         "--ServerApp.disable_check_xsrf=True"] + (["--allow-root"] if os.geteuid() == 0 else []),
        cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    t0 = time.time()
    while True:
        try:
            urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=5).read()
            break
        except OSError:
            if proc.poll() is not None or time.time() - t0 > 180:
                proc.kill()
                raise AssertionError("JupyterLab did not start:\n" + (root / "lab.log").read_text()[-4000:])
            time.sleep(0.5)
    yield {"root": root, "base": base, "token": token}
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
    log.close()


def _notebook(path, out, backend, mesh):
    cells = [
        "import pbvr\n"
        f"w = pbvr.show({str(mesh)!r}, backend={backend!r}, size=(400, 300))\n"
        "w",
        # The picture and scene shown; then a scene set from Python: the camera twice as far.
        "import json\n"
        f"out = {str(out)!r}\n"
        "w.picture().save(out + '/picture_a.png')\n"
        "w.scene.save(out + '/scene_a.json')\n"
        "s = w.scene\n"
        "c = s.camera\n"
        "c['position'] = [f + 2 * (p - f) for p, f in zip(c['position'], c['focal_point'])]\n"
        "s.camera = c\n"
        "w.scene = s\n"
        "json.dump(c['position'], open(out + '/position_set.json', 'w'))\n"
        "open(out + '/done1', 'w').write('ok')",
        "w.picture().save(out + '/picture_b.png')\n"
        "w.scene.save(out + '/scene_b.json')\n"
        "state = w.get_state()\n"
        "info = {'status': w.status, 'bytes_sent': w.bytes_sent, 'state_bytes': len(json.dumps(state, default=str)),\n"
        "        'mesh_bytes': sum(len(b) for b in w.mesh._wire()[1])}\n"
        "open(out + '/info.json', 'w').write(json.dumps(info))\n"
        "open(out + '/done2', 'w').write('ok')",
    ]
    nb = {
        "nbformat": 4, "nbformat_minor": 5,
        "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}},
        "cells": [{"cell_type": "code", "id": f"c{i}", "metadata": {}, "execution_count": None, "outputs": [],
                   "source": src} for i, src in enumerate(cells)],
    }
    path.write_text(json.dumps(nb))


@pytest.mark.parametrize(
    "backend,mesh_path,expect,volumes",
    [("auto", RFA, "webgpu", 1), ("cpu", RFA, "cpu", 1), ("cpu", SERIES, "cpu", 3)],
    ids=["webgpu", "cpu", "series"],
)
def test_show_in_jupyterlab_matches_pbvr_render(lab, tmp_path, backend, mesh_path, expect, volumes, cli):
    assert mesh_path.exists(), f"{mesh_path} missing"
    browser_gpu = "webgpu"
    chromium = _chromium()
    driver = _driver()
    out = tmp_path / "out"
    out.mkdir()
    label = f"{backend}_{mesh_path.stem}"
    name = f"show_{label}.ipynb"
    _notebook(lab["root"] / name, out, backend, mesh_path)
    # A workspace of its own, reset: only this notebook open.
    url = f"{lab['base']}/lab/workspaces/{label}/tree/{name}?reset&token={lab['token']}"
    env = dict(os.environ, CHROMIUM=chromium)
    r = subprocess.run(["node", str(driver), url, str(out), "16", browser_gpu], env=env,
                       capture_output=True, text=True, timeout=900)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    assert r.returncode == 0 and lines, f"driver failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    drive = json.loads(lines[-1])
    info = json.loads((out / "info.json").read_text())
    assert info["status"]["backend"] == expect, info["status"]
    assert info["status"]["ensembles_at_rest"] >= 16, info["status"]
    assert info["status"]["error"] is None, info["status"]
    # What travels: the synced state is small whatever the mesh; the mesh is its arrays' bytes.
    assert info["state_bytes"] < 256 * 1024, info["state_bytes"]
    # A series sends every step; its viewer holds them all.
    assert drive["widget"].get("volumes") == str(volumes), drive["widget"]
    mesh = pbvr.read(str(mesh_path))
    arrays = mesh.n_points * 12 + mesh.n_tetrahedra * 16 + sum(
        (mesh.n_points if f["location"] == "point" else mesh.n_tetrahedra) * f["components"] * 4 for f in mesh.fields)
    assert info["mesh_bytes"] == arrays
    # Each picture is `pbvr render` of the scene it came with.
    metrics = {}
    for k in ("a", "b"):
        ref = out / f"ref_{k}.png"
        cli("render", out / f"scene_{k}.json", "-o", ref, "--backend", "cpu")
        metrics[k] = pbvr.compare(str(out / f"picture_{k}.png"), str(ref))
    print(json.dumps({"backend": backend, "drive": drive, "compare": metrics, "info": info}))
    for k, m in metrics.items():
        assert m["within_2"] >= 0.99, (k, m)
    # The scene set from Python is the one shown: its camera came back, and the view changed.
    set_pos = json.loads((out / "position_set.json").read_text())
    got = pbvr.Scene.load(str(out / "scene_b.json")).camera["position"]
    assert max(abs(a - b) for a, b in zip(got, set_pos)) <= 1e-9 * max(map(abs, set_pos)), (got, set_pos)
    ab = pbvr.compare(str(out / "picture_a.png"), str(out / "picture_b.png"))
    assert ab["within_2"] < 0.9, ab
    keep = os.environ.get("PBVR_NOTEBOOK_OUT")
    if keep:
        pathlib.Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(out / "widget.png", pathlib.Path(keep) / f"widget_{label}.png")
