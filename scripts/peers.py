#!/usr/bin/env python3
"""Peers, side by side: render scene files with VTK's unstructured volume
mappers and with pbvr, in one run, and report time per frame and PSNR against
the reference images.

VTK mappers: ray cast (vtkUnstructuredGridVolumeRayCastMapper), projected
tetrahedra (vtkProjectedTetrahedraMapper), ZSweep. Opacity points are handed to
VTK as the extinction -ln(1 - a) per unit distance, since VTK's unstructured
mappers read scalar opacity as an attenuation coefficient (SCENE.md's `a` is
"a slab of unit_distance attenuates by 1 - a"). Off screen through Mesa's
OSMesa (apt-get install libosmesa6; pip install vtk numpy pillow).

The ray integrator defaults to VTK's homogeneous one (as in the script that
made the shared references' conventions); `--integrator auto` leaves VTK's own
choice, which came out at ~14 dB here.

pbvr: `pbvr render SCENE --mode physical --ensembles R --json` for several R,
then PSNR with the same function as the VTK images.

Usage: scripts/peers.py SCENE.json [SCENE.json ...] --reference-dir DIR
           [--pbvr target/release/pbvr] [--mappers raycast,projected,zsweep]
           [--ensembles 1,4,16] [--out-dir out/peers] [--json out.json]
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402


def psnr(a_path, b_path):
    a = np.asarray(Image.open(a_path).convert("RGB"), dtype=np.float64)
    b = np.asarray(Image.open(b_path).convert("RGB"), dtype=np.float64)
    if a.shape != b.shape:
        raise SystemExit(f"peers: {a_path} is {a.shape}, {b_path} is {b.shape}")
    mse = np.mean((a - b) ** 2)
    return math.inf if mse == 0 else 10.0 * math.log10(255.0 ** 2 / mse)


def vtk_render(scene_path, mapper_name, out_png, integrator="homogeneous"):
    import vtk

    with open(scene_path) as fh:
        sc = json.load(fh)
    mesh_path = os.path.join(os.path.dirname(os.path.abspath(scene_path)), sc["mesh"])
    reader = vtk.vtkXMLUnstructuredGridReader() if mesh_path.endswith(".vtu") else vtk.vtkUnstructuredGridReader()
    reader.SetFileName(mesh_path)
    reader.Update()
    grid = reader.GetOutput()
    grid.GetPointData().SetActiveScalars(sc["field"])
    tf = sc["transfer_function"]
    ctf = vtk.vtkColorTransferFunction()
    rgb = tf["rgb_points"]
    for i in range(0, len(rgb), 4):
        ctf.AddRGBPoint(*rgb[i:i + 4])
    otf = vtk.vtkPiecewiseFunction()
    op = tf["opacity_points"]
    for i in range(0, len(op), 2):
        a = min(max(float(op[i + 1]), 0.0), 1.0)
        otf.AddPoint(op[i], 20.0 if a >= 1.0 else -math.log1p(-a))
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(tf.get("unit_distance", 1.0))
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    mapper = {
        "raycast": vtk.vtkUnstructuredGridVolumeRayCastMapper,
        "projected": vtk.vtkProjectedTetrahedraMapper,
        "zsweep": vtk.vtkUnstructuredGridVolumeZSweepMapper,
    }[mapper_name]()
    integ = {"linear": vtk.vtkUnstructuredGridLinearRayIntegrator,
             "partial": vtk.vtkUnstructuredGridPartialPreIntegration,
             "preint": vtk.vtkUnstructuredGridPreIntegration,
             "homogeneous": vtk.vtkUnstructuredGridHomogeneousRayIntegrator}.get(integrator)
    if integ is not None and mapper_name != "projected":
        mapper.SetRayIntegrator(integ())
    mapper.SetInputData(grid)
    vol = vtk.vtkVolume()
    vol.SetMapper(mapper)
    vol.SetProperty(prop)
    img = sc["image"]
    ren = vtk.vtkRenderer()
    ren.SetBackground(*img.get("background", [0, 0, 0]))
    ren.AddVolume(vol)
    c = sc["camera"]
    cam = ren.GetActiveCamera()
    cam.SetPosition(*c["position"])
    cam.SetFocalPoint(*c["focal_point"])
    cam.SetViewUp(*c.get("view_up", [0, 1, 0]))
    if "parallel_scale" in c:
        cam.ParallelProjectionOn()
        cam.SetParallelScale(c["parallel_scale"])
    else:
        cam.SetViewAngle(c.get("view_angle", 30.0))
    ren.ResetCameraClippingRange()
    rw = vtk.vtkRenderWindow()
    rw.SetOffScreenRendering(1)
    rw.SetSize(img["width"], img["height"])
    rw.AddRenderer(ren)
    t0 = time.perf_counter()
    rw.Render()
    dt = time.perf_counter() - t0
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(rw)
    grab.ReadFrontBufferOff()
    grab.Update()
    w = vtk.vtkPNGWriter()
    w.SetFileName(out_png)
    w.SetInputConnection(grab.GetOutputPort())
    w.Write()
    return dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--reference-dir", required=True)
    ap.add_argument("--pbvr", default="target/release/pbvr")
    ap.add_argument("--mappers", default="raycast,projected,zsweep")
    ap.add_argument("--ensembles", default="1,4,16")
    ap.add_argument("--out-dir", default="out/peers")
    ap.add_argument("--json", default=None)
    ap.add_argument("--integrator", default="homogeneous",
                    choices=["auto", "linear", "partial", "preint", "homogeneous"],
                    help="VTK ray integrator for raycast/zsweep (homogeneous, as the reference script; "
                         "VTK's auto choice gives ~14 dB here)")
    a = ap.parse_args()
    os.makedirs(a.out_dir, exist_ok=True)
    rows = []
    for scene in a.scenes:
        name = os.path.splitext(os.path.basename(scene))[0]
        ref = os.path.join(a.reference_dir, name + ".png")
        for m in [x for x in a.mappers.split(",") if x]:
            out = os.path.join(a.out_dir, f"{name}_vtk_{m}.png")
            dt = vtk_render(scene, m, out, a.integrator)
            row = {"scene": name, "renderer": f"vtk-{m}", "seconds": dt, "psnr": psnr(out, ref)}
            print(json.dumps(row), flush=True)
            rows.append(row)
        for r in [int(x) for x in a.ensembles.split(",") if x]:
            out = os.path.join(a.out_dir, f"{name}_pbvr_physical_e{r}.png")
            t0 = time.perf_counter()
            res = subprocess.run([a.pbvr, "render", scene, "-o", out, "--mode", "physical",
                                  "--ensembles", str(r), "--json"], capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if res.returncode != 0:
                raise SystemExit(f"peers: pbvr failed on {scene}: {res.stderr.strip()}")
            stats = json.loads(res.stdout)
            row = {"scene": name, "renderer": f"pbvr-physical-e{r}",
                   "seconds": stats.get("frame_ms", wall * 1e3) / 1e3, "process_seconds": wall,
                   "psnr": psnr(out, ref), "candidates": stats.get("candidates")}
            print(json.dumps(row), flush=True)
            rows.append(row)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    sys.exit(main())
