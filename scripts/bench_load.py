# Load-time comparison of pbvr and VTK, interleaved rounds, medians. Each round, for each
# PBVR_BIN given (e.g. a "before" and an "after" build), and for VTK:
#   pbvr process  `pbvr info --json FILE` as a whole process, wall time (start-up, load,
#                 info's own derived statistics and JSON, exit);
#   pbvr cold     that run's in-process load time (`load_seconds`: open/map the file, parse,
#                 validate, split, orient, volumes, bounds, field ranges) — the first load of a
#                 fresh process, so every buffer is fresh memory (page faults);
#   pbvr warm     `pbvr info --json --repeat R FILE`: the median of loads 2..R in one process
#                 (the allocator hands back memory the earlier loads already touched);
#   vtk cold/warm a fresh Python process (vtk imported first, not timed) timing R calls of
#                 `vtkUnstructuredGridReader().Update()` (vtkXMLUnstructuredGridReader for
#                 .vtu), a fresh reader each: the first is cold, the median of 2..R warm.
# Usage: python3 scripts/bench_load.py FILE PBVR_BIN [PBVR_BIN...] [--rounds N] [--repeat R]
# (needs `pip install vtk`; PBVR_BIN must know `info --repeat`, else only process/cold).
import time, subprocess, statistics, sys, json

args = sys.argv[1:]
opt = {"--rounds": 9, "--repeat": 6}
for k in list(opt):
    if k in args:
        i = args.index(k)
        opt[k] = int(args[i + 1])
        del args[i : i + 2]
rounds, rep = opt["--rounds"], opt["--repeat"]
f, exes = args[0], args[1:]
reader = "vtkUnstructuredGridReader" if f.endswith(".vtk") else "vtkXMLUnstructuredGridReader"
VTK = f"""
import vtk, time, json
ts = []
for i in range({rep}):
    r = vtk.{reader}()
    r.SetFileName({f!r})
    t = time.perf_counter()
    r.Update()
    ts.append(time.perf_counter() - t)
    del r
print(json.dumps(ts))
"""
R = {e: {"process": [], "cold": [], "warm": []} for e in exes + ["vtk"]}
for i in range(rounds):
    for e in exes:
        t = time.perf_counter()
        out = subprocess.run([e, "info", "--json", f], stdout=subprocess.PIPE, check=True).stdout
        R[e]["process"].append(time.perf_counter() - t)
        R[e]["cold"].append(json.loads(out)["load_seconds"])
        o = subprocess.run([e, "info", "--json", "--repeat", str(rep), f], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        if o.returncode == 0:
            R[e]["warm"].append(statistics.median(json.loads(o.stdout)["load_seconds_repeat"][1:]))
    ts = json.loads(subprocess.run([sys.executable, "-c", VTK], stdout=subprocess.PIPE, check=True).stdout)
    R["vtk"]["cold"].append(ts[0])
    R["vtk"]["warm"].append(statistics.median(ts[1:]))
med = lambda xs: statistics.median(xs) if xs else float("nan")
show = lambda xs: "median %.4f (min %.4f, max %.4f)" % (med(xs), min(xs), max(xs)) if xs else "n/a"
print("file:", f, "rounds:", rounds, "repeat:", rep)
for e in ["vtk"] + exes:
    print(e)
    for k, ref in [("process", "cold"), ("cold", "cold"), ("warm", "warm")]:
        if R[e][k]:
            ratio = "" if e == "vtk" else "  ratio to vtk %s %.2f" % (ref, med(R[e][k]) / med(R["vtk"][ref]))
            print("  %-8s s: %s%s" % (k, show(R[e][k]), ratio))
