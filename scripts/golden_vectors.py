#!/usr/bin/env python3
"""Writes crates/pbvr-kernels/golden/vectors.json: inputs and exact outputs of
pbvr's per-particle rules, computed by a second, independent implementation
(this file: Python integers masked to 32 bits, IEEE single precision emulated
by rounding every operation to f32 through `struct`; exact for + − × ÷ and √,
since a double holds more than 2·24 + 2 bits).

The Rust kernels (`cargo test -p pbvr-kernels --test golden`) and every port
(the WGSL shaders of pbvr-gpu) must reproduce these values bit for bit. Run it
again only when a rule changes on purpose: `python3 scripts/golden_vectors.py`.
Needs nothing beyond the Python standard library.
"""
import json
import math
import os
import struct

M = 0xFFFFFFFF


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def bits(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


def add(a, b):
    return f32(a + b)


def sub(a, b):
    return f32(a - b)


def mul(a, b):
    return f32(a * b)


def div(a, b):
    return f32(a / b)


def pcg4d(v):
    x, y, z, w = [(a * 1664525 + 1013904223) & M for a in v]
    x = (x + y * w) & M
    y = (y + z * x) & M
    z = (z + x * y) & M
    w = (w + y * z) & M
    x ^= x >> 16
    y ^= y >> 16
    z ^= z >> 16
    w ^= w >> 16
    x = (x + y * w) & M
    y = (y + z * x) & M
    z = (z + x * y) & M
    w = (w + y * z) & M
    return [x, y, z, w]


def words(seed, cell, ensemble, index):
    return pcg4d([index, cell, ensemble, seed])


def unit(x):
    return f32((x >> 8) * (1.0 / 16777216.0))


def fold(s, t, u):
    if add(s, t) > 1.0:
        s, t = sub(1.0, s), sub(1.0, t)
    if add(t, u) > 1.0:
        tmp = u
        u = sub(sub(1.0, s), t)
        t = sub(1.0, tmp)
    elif add(add(s, t), u) > 1.0:
        tmp = u
        u = sub(add(add(s, t), u), 1.0)
        s = sub(sub(1.0, t), tmp)
    return [s, t, u]


CELL_STREAM = M
TABLE_SIZE = 4096
DEPTH_BITS, SCALAR_BITS = 20, 12
DEPTH_MAX_Q = (1 << DEPTH_BITS) - 2


def expected_split(e):
    floor = int(e)
    f = (e - floor) * 4294967296.0
    frac = M if f >= 4294967295.0 else int(f)
    return floor, frac


def cell_count(floor, frac, seed, cell, ensemble):
    r = words(seed, cell, ensemble, CELL_STREAM)[0]
    return floor + (1 if r < frac else 0)


def lin_new(v):
    return v[0], [sub(v[1], v[0]), sub(v[2], v[0]), sub(v[3], v[0])]


def lin_at(l, b):
    v0, d = l
    return add(add(add(v0, mul(b[0], d[0])), mul(b[1], d[1])), mul(b[2], d[2]))


def table_coord(lo, scale, s):
    last = float(TABLE_SIZE - 1)
    t = mul(sub(s, lo), scale)
    if math.isnan(t):
        t = 0.0
    t = min(max(t, 0.0), last)
    i = min(int(t), TABLE_SIZE - 2)
    return i, sub(t, float(i))


def table_eval(lo, scale, values, s):
    i, f = table_coord(lo, scale, s)
    a, b = values[i], values[i + 1]
    return add(a, mul(f, sub(b, a)))


def weight_table():
    step = f32(1.0 / 4095.0)
    return [mul(float(i), step) for i in range(TABLE_SIZE)]


def candidate(frame, cell, j, lo, scale, values):
    r = words(frame["seed"], cell["cell"], frame["ensemble"], j)
    b = fold(unit(r[0]), unit(r[1]), unit(r[2]))
    scal = lin_new([f32(x) for x in cell["scalars"]])
    s = lin_at(scal, b)
    w = table_eval(lo, scale, values, s)
    u = unit(r[3])
    k = f32(cell["k"])
    persp = frame.get("perspective")
    if persp is None and not (u < mul(w, k)):
        return {"outcome": "rejected"}
    hv = [[f32(c) for c in v] for v in cell["homogeneous"]]
    h = [lin_at(lin_new([hv[0][c], hv[1][c], hv[2][c], hv[3][c]]), b) for c in range(4)]
    z = h[2]
    if not (z >= f32(frame["z_near"])):
        return {"outcome": "rejected"}
    inv_w = div(1.0, h[3])
    x, y = mul(h[0], inv_w), mul(h[1], inv_w)
    if persp is not None:
        cx, cy, c = (f32(v) for v in persp)
        du, dv = mul(sub(x, cx), c), mul(sub(y, cy), c)
        g = f32(math.sqrt(add(add(1.0, mul(du, du)), mul(dv, dv))))
        ratio = div(mul(mul(w, k), g), mul(z, z))
        if not (u < ratio):
            return {"outcome": "rejected"}
    W, H = frame["width"], frame["height"]
    if x >= 0.0 and x < float(W) and y >= 0.0 and y < float(H):
        return {"outcome": "drawn", "index": int(y) * W + int(x), "depth": bits(z), "scalar": bits(s)}
    return {"outcome": "offscreen"}


OCT_STEPS, OCT_HALF = 1022, 511.0
UNSHADED = (1 << 20) - 1


def sqrt32(x):
    return f32(math.sqrt(x))


def sign(x):
    return 1.0 if x >= 0.0 else -1.0


def quantise(t):
    q = add(add(mul(t, OCT_HALF), OCT_HALF), 0.5)
    return min(int(max(q, 0.0)), OCT_STEPS)


def encode_normal(g, g_min2):
    m2 = add(add(mul(g[0], g[0]), mul(g[1], g[1])), mul(g[2], g[2]))
    if not (m2 >= g_min2) or not (m2 > 0.0) or not (m2 < math.inf):
        return UNSHADED
    n = [-g[0], -g[1], -g[2]]
    l1 = add(add(abs(n[0]), abs(n[1])), abs(n[2]))
    u, v = div(n[0], l1), div(n[1], l1)
    if n[2] < 0.0:
        au, av = abs(u), abs(v)
        u, v = mul(sub(1.0, av), sign(u)), mul(sub(1.0, au), sign(v))
    return quantise(u) | (quantise(v) << 10)


def decode_normal(code):
    qu, qv = code & 0x3FF, (code >> 10) & 0x3FF
    if qu > OCT_STEPS or qv > OCT_STEPS:
        return None
    u, v = div(sub(float(qu), OCT_HALF), OCT_HALF), div(sub(float(qv), OCT_HALF), OCT_HALF)
    z = sub(sub(1.0, abs(u)), abs(v))
    if z < 0.0:
        au, av = abs(u), abs(v)
        u, v = mul(sub(1.0, av), sign(u)), mul(sub(1.0, au), sign(v))
    r = div(1.0, sqrt32(add(add(mul(u, u), mul(v, v)), mul(z, z))))
    return [mul(u, r), mul(v, r), mul(z, r)]


def blinn_phong(c, n, l, v, k):
    """The lit colour in double precision (the contract allows powf's rounding)."""
    dot = lambda a, b: sum(x * y for x, y in zip(a, b))
    h = [a + b for a, b in zip(l, v)]
    hh = dot(h, h)
    nl = dot(n, l)
    nh = dot(n, h) / math.sqrt(hh) if hh > 0 else 0.0
    if k["two_sided"]:
        nl, nh = abs(nl), abs(nh)
    elif nl > 0:
        nh = max(nh, 0.0)
    else:
        nl, nh = 0.0, 0.0
    spec = k["specular"] * nh ** k["specular_power"] if nh > 0 else 0.0
    d = k["ambient"] + k["diffuse"] * nl
    return [x * d + spec for x in c]


def shade_vectors():
    gv = []
    for i in range(48):
        r = words(5, i, 1, 7 * i)
        g = [f32(mul(sub(unit(r[k]), 0.5), 8.0)) for k in range(3)]
        gv.append(g)
    gv += [[0.0, 0.0, -1.0], [0.0, 0.0, 2.0], [-3.0, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 0.0],
           [1.0, -1.0, 1.0], [-0.25, 0.5, -0.125]]
    enc = []
    for g in gv:
        g = [f32(x) for x in g]
        for g_min2 in [0.0, f32(1e-4)]:
            code = encode_normal(g, g_min2)
            n = decode_normal(code)
            enc.append({"gradient": [bits(x) for x in g], "g_min2": bits(g_min2), "code": code,
                        "normal": None if n is None else [bits(x) for x in n]})
    lights = []
    ks = [{"ambient": 0.1, "diffuse": 0.7, "specular": 0.2, "specular_power": 10.0, "two_sided": True},
          {"ambient": 0.3, "diffuse": 0.5, "specular": 0.8, "specular_power": 100.0, "two_sided": False},
          {"ambient": 0.4, "diffuse": 0.6, "specular": 0.0, "specular_power": 1.0, "two_sided": False}]
    for i in range(24):
        r = words(9, i, 2, i)
        def unitvec(a, b, c):
            x = [unit(a) - 0.5, unit(b) - 0.5, unit(c) - 0.5]
            m = math.sqrt(sum(t * t for t in x))
            return [f32(t / m) for t in x]
        n = decode_normal(encode_normal([f32(unit(r[0]) - 0.5), f32(unit(r[1]) - 0.5), f32(unit(r[2]) - 0.5)], 0.0))
        l = unitvec(r[3], r[1] ^ 0x5555, r[2] ^ 0xAAAA)
        v = [0.0, 0.0, 1.0] if i % 2 == 0 else unitvec(r[0] ^ 77, r[3] ^ 99, r[1] ^ 123)
        c = [f32(unit(r[k] ^ 0x1234) ) for k in range(3)]
        k = ks[i % 3]
        lights.append({"color": c, "normal": n, "light": l, "view": v, "lighting": k,
                       "output": blinn_phong(c, n, l, v, k)})
    return {"encode": enc, "lighting": lights}


def main():
    out = {"about": "pbvr kernel contract: see crates/pbvr-kernels/golden/README.md"}
    hv = []
    for i in range(24):
        v = [i * 7919 & M, (i * 104729 + 3) & M, i % 5, (0xDEADBEEF * (i + 1)) & M]
        hv.append({"input": v, "output": pcg4d(v)})
    hv.append({"input": [1, 2, 3, 4], "output": pcg4d([1, 2, 3, 4])})
    hv.append({"input": [M, M, M, M], "output": pcg4d([M, M, M, M])})
    out["pcg4d"] = hv
    out["unit"] = [{"word": w, "bits": bits(unit(w))} for w in [0, 1, 255, 256, 0x80000000, M, 123456789]]
    fv = []
    for i in range(64):
        r = words(11, i, 0, 3 * i)
        u = [unit(r[0]), unit(r[1]), unit(r[2])]
        fv.append({"input": [bits(x) for x in u], "output": [bits(x) for x in fold(*u)]})
    for u in [[0.0, 0.0, 0.0], [0.99999994, 0.99999994, 0.99999994], [0.5, 0.5, 0.5], [0.9, 0.2, 0.7]]:
        u = [f32(x) for x in u]
        fv.append({"input": [bits(x) for x in u], "output": [bits(x) for x in fold(*u)]})
    out["fold"] = fv
    cv = []
    for i, e in enumerate([0.0, 0.25, 0.5, 1.0, 1.75, 3.999999, 12.0625, 1000.3, 65535.5, 4e9 + 0.7]):
        for cell in [0, 17, 123456]:
            fl, fr = expected_split(e)
            cv.append({"expected": e, "floor": fl, "frac": fr, "seed": 1 + i, "cell": cell, "ensemble": i % 3,
                       "count": cell_count(fl, fr, 1 + i, cell, i % 3)})
    out["count"] = cv
    offsets = [0, 0, 3, 3, 3, 7, 8, 12, 12, 20]
    loc = []
    for j in range(20):
        cell = max(i for i in range(len(offsets) - 1) if offsets[i] <= j)
        loc.append({"j": j, "cell": cell})
    out["locate"] = {"offsets": offsets, "cases": loc}
    lo, scale = f32(-1.0), f32(4095.0 / 3.0)
    values = weight_table()
    out["table"] = {"lo": bits(lo), "scale": bits(scale),
                    "values": "entry i = f32(i) * f32(1/4095), computed in f32",
                    "cases": [{"s": bits(f32(s)), "coord": [table_coord(lo, scale, f32(s))[0],
                                                           bits(table_coord(lo, scale, f32(s))[1])],
                               "eval": bits(table_eval(lo, scale, values, f32(s)))}
                              for s in [-5.0, -1.0, -0.3337, 0.0, 0.5, 1.2345, 1.9999, 2.0, 7.0]]}
    frames = [
        {"seed": 7, "ensemble": 0, "width": 64, "height": 48, "z_near": 0.5, "perspective": None},
        {"seed": 3, "ensemble": 2, "width": 90, "height": 60, "z_near": 0.1, "perspective": [45.0, 30.0, 0.0123]},
    ]
    cells = [
        {"cell": 5, "scalars": [-0.5, 0.25, 1.0, 1.9], "k": 1.0,
         "homogeneous": [[10.0, 12.0, 2.0, 1.0], [50.0, 8.0, 3.0, 1.0], [30.0, 40.0, 2.5, 1.0], [20.0, 20.0, 0.2, 1.0]]},
        {"cell": 99, "scalars": [0.0, 0.0, 2.0, 0.5], "k": 0.75,
         "homogeneous": [[100.0, 80.0, 4.0, 4.0], [200.0, 90.0, 5.0, 5.0], [150.0, 200.0, 4.5, 4.5], [-30.0, 60.0, 3.0, 3.0]]},
    ]
    cand = []
    for fi, fr in enumerate(frames):
        for ci, ce in enumerate(cells):
            for j in range(48):
                o = candidate(fr, ce, j, lo, scale, values)
                o.update({"frame": fi, "cell": ci, "j": j})
                cand.append(o)
    out["candidate"] = {"frames": frames, "cells": cells, "cases": cand}
    kv = []
    for d, s in [(1.5, 7.0), (2.5, -3.0), (1e-3, 0.0), (123.456, 99.5)]:
        d, s = f32(d), f32(s)
        kv.append({"depth": bits(d), "scalar": bits(s), "key": (bits(d) << 32) | bits(s)})
    out["pack64"] = kv
    z_lo, z_hi = f32(0.25), f32(40.0)
    dscale = div(float(DEPTH_MAX_Q), sub(z_hi, z_lo))
    qv = []
    for z in [0.25, 0.1, 1.0, 17.3, 39.99, 40.0, 55.0]:
        z = f32(z)
        t = min(max(mul(sub(z, z_lo), dscale), 0.0), float(DEPTH_MAX_Q))
        q = int(t)
        for s in [-1.0, 0.6, 2.0]:
            i, f = table_coord(lo, scale, f32(s))
            idx = i + (1 if f >= 0.5 else 0)
            qv.append({"depth": bits(z), "scalar": bits(f32(s)), "q": q, "index": idx,
                       "key": (q << SCALAR_BITS) | idx})
    out["pack32"] = {"z_lo": bits(z_lo), "z_hi": bits(z_hi), "scale": bits(dscale), "cases": qv}
    zv = []
    for c, z, zmin, zmax, bg in [([1.0, 0.5, 0.25], 2.0, 1.0, 3.0, [0.0, 0.0, 0.1]),
                                 ([0.3, 0.6, 0.9], 1.0, 1.0, 1.0, [1.0, 1.0, 1.0]),
                                 ([0.3, 0.6, 0.9], 7.7, 1.1, 9.3, [0.2, 0.4, 0.6])]:
        c, bg = [f32(x) for x in c], [f32(x) for x in bg]
        z, zmin, zmax = f32(z), f32(zmin), f32(zmax)
        if zmax > zmin:
            zeta = div(sub(zmax, z), sub(zmax, zmin))
            r = [add(mul(zeta, c[i]), mul(sub(1.0, zeta), bg[i])) for i in range(3)]
        else:
            r = c
        zv.append({"color": [bits(x) for x in c], "z": bits(z), "z_min": bits(zmin), "z_max": bits(zmax),
                   "background": [bits(x) for x in bg], "output": [bits(x) for x in r]})
    out["zeta_blend"] = zv
    out["shade"] = shade_vectors()
    path = os.path.join(os.path.dirname(__file__), "..", "crates", "pbvr-kernels", "golden", "vectors.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print("wrote", os.path.normpath(path), "-", len(cand), "candidates")


if __name__ == "__main__":
    main()
