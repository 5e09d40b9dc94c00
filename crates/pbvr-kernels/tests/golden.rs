//! The kernel contract: every rule reproduces `golden/vectors.json` (written by an independent
//! implementation, `scripts/golden_vectors.py`) bit for bit.

use pbvr_kernels::accept::Perspective;
use pbvr_kernels::count::{cell_count, locate, Expected};
use pbvr_kernels::fold::{fold, Linear};
use pbvr_kernels::hash::{pcg4d, unit};
use pbvr_kernels::key::{pack32, pack64, DepthRange};
use pbvr_kernels::lut::{Table, TABLE_SIZE};
use pbvr_kernels::particle::{candidate, CellConsts, Density, FrameConsts, Outcome};
use pbvr_kernels::resolve::zeta_blend;
use serde_json::Value;

fn vectors() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/golden/vectors.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("golden/vectors.json")).expect("valid JSON")
}

fn u(v: &Value) -> u32 {
    v.as_u64().expect("unsigned") as u32
}

fn f(v: &Value) -> f32 {
    f32::from_bits(u(v))
}

fn arr<const N: usize>(v: &Value, g: impl Fn(&Value) -> f32) -> [f32; N] {
    std::array::from_fn(|i| g(&v[i]))
}

fn table(v: &Value) -> (Table, Vec<[f32; 1]>) {
    let t = &v["table"];
    let step = 1.0f32 / 4095.0;
    (Table { lo: f(&t["lo"]), scale: f(&t["scale"]) }, (0..TABLE_SIZE).map(|i| [i as f32 * step]).collect())
}

#[test]
fn hash_unit_fold() {
    let v = vectors();
    for c in v["pcg4d"].as_array().unwrap() {
        let input: [u32; 4] = std::array::from_fn(|i| u(&c["input"][i]));
        let want: [u32; 4] = std::array::from_fn(|i| u(&c["output"][i]));
        assert_eq!(pcg4d(input), want, "pcg4d {input:?}");
    }
    for c in v["unit"].as_array().unwrap() {
        assert_eq!(unit(u(&c["word"])).to_bits(), u(&c["bits"]));
    }
    for c in v["fold"].as_array().unwrap() {
        let i: [f32; 3] = arr(&c["input"], f);
        let got = fold(i[0], i[1], i[2]).map(f32::to_bits);
        let want: [u32; 3] = std::array::from_fn(|k| u(&c["output"][k]));
        assert_eq!(got, want, "fold {i:?}");
    }
}

#[test]
fn counts_and_locate() {
    let v = vectors();
    for c in v["count"].as_array().unwrap() {
        let e = Expected::of(c["expected"].as_f64().unwrap());
        assert_eq!((e.floor, e.frac), (u(&c["floor"]), u(&c["frac"])), "split {}", c["expected"]);
        assert_eq!(cell_count(e, u(&c["seed"]), u(&c["cell"]), u(&c["ensemble"])), u(&c["count"]));
    }
    let offsets: Vec<u32> = v["locate"]["offsets"].as_array().unwrap().iter().map(u).collect();
    for c in v["locate"]["cases"].as_array().unwrap() {
        assert_eq!(locate(&offsets, u(&c["j"])), u(&c["cell"]) as usize, "j {}", c["j"]);
    }
}

#[test]
fn table_keys_zeta() {
    let v = vectors();
    let (t, values) = table(&v);
    for c in v["table"]["cases"].as_array().unwrap() {
        let s = f(&c["s"]);
        let (i, fr) = t.coord(s);
        assert_eq!((i as u32, fr.to_bits()), (u(&c["coord"][0]), u(&c["coord"][1])), "coord {s}");
        assert_eq!(t.eval(&values, s)[0].to_bits(), u(&c["eval"]), "eval {s}");
    }
    for c in v["pack64"].as_array().unwrap() {
        assert_eq!(pack64(f(&c["depth"]), f(&c["scalar"])), c["key"].as_u64().unwrap());
    }
    let p = &v["pack32"];
    let r = DepthRange::new(f(&p["z_lo"]), f(&p["z_hi"]));
    assert_eq!(r.scale.to_bits(), u(&p["scale"]));
    for c in p["cases"].as_array().unwrap() {
        let (q, i) = (r.quantise(f(&c["depth"])), t.nearest(f(&c["scalar"])));
        assert_eq!((q, i, pack32(q, i)), (u(&c["q"]), u(&c["index"]), u(&c["key"])), "{c}");
    }
    for c in v["zeta_blend"].as_array().unwrap() {
        let got = zeta_blend(arr(&c["color"], f), f(&c["z"]), f(&c["z_min"]), f(&c["z_max"]), arr(&c["background"], f));
        let want: [u32; 3] = std::array::from_fn(|k| u(&c["output"][k]));
        assert_eq!(got.map(f32::to_bits), want);
    }
}

#[test]
fn whole_candidates() {
    let v = vectors();
    let (t, values) = table(&v);
    let cand = &v["candidate"];
    let frames: Vec<FrameConsts> = cand["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|fr| FrameConsts {
            seed: u(&fr["seed"]),
            ensemble: u(&fr["ensemble"]),
            width: u(&fr["width"]),
            height: u(&fr["height"]),
            z_near: fr["z_near"].as_f64().unwrap() as f32,
            density: match fr["perspective"].as_array() {
                None => Density::Paper,
                Some(p) => Density::Perspective(Perspective {
                    cx: p[0].as_f64().unwrap() as f32,
                    cy: p[1].as_f64().unwrap() as f32,
                    c: p[2].as_f64().unwrap() as f32,
                }),
            },
        })
        .collect();
    let num = |x: &Value| x.as_f64().unwrap() as f32;
    let cells: Vec<CellConsts> = cand["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| CellConsts {
            cell: u(&c["cell"]),
            scalar: Linear::<f32>::new(arr(&c["scalars"], num)),
            position: Linear::<[f32; 4]>::new(std::array::from_fn(|k| arr(&c["homogeneous"][k], num))),
            k: num(&c["k"]),
            color: None,
            normal: None,
        })
        .collect();
    let mut seen = [0usize; 3];
    for c in cand["cases"].as_array().unwrap() {
        let (fr, ce) = (&frames[c["frame"].as_u64().unwrap() as usize], &cells[c["cell"].as_u64().unwrap() as usize]);
        let got = candidate(fr, ce, u(&c["j"]), |s| t.eval(&values, s)[0]);
        match (c["outcome"].as_str().unwrap(), got) {
            ("rejected", Outcome::Rejected) => seen[0] += 1,
            ("offscreen", Outcome::OffScreen) => seen[1] += 1,
            ("drawn", Outcome::Drawn { index, depth, scalar }) => {
                assert_eq!(
                    (index, depth.to_bits(), scalar.to_bits()),
                    (u(&c["index"]), u(&c["depth"]), u(&c["scalar"])),
                    "{c}"
                );
                seen[2] += 1;
            }
            (want, got) => panic!("candidate {c}: want {want}, got {got:?}"),
        }
    }
    assert!(seen.iter().all(|&n| n > 0), "every outcome is exercised: {seen:?}");
}

#[test]
fn normals_and_lighting() {
    use pbvr_kernels::shade::{decode_normal, encode_normal, shade, Lighting};
    let v = vectors();
    let sh = &v["shade"];
    for c in sh["encode"].as_array().unwrap() {
        let g: [f32; 3] = arr(&c["gradient"], f);
        let code = encode_normal(g, f(&c["g_min2"]));
        assert_eq!(code, u(&c["code"]), "encode {c}");
        let n = decode_normal(code).map(|n| n.map(f32::to_bits));
        let want = c["normal"].as_array().map(|a| std::array::from_fn::<u32, 3, _>(|k| u(&a[k])));
        assert_eq!(n, want, "decode {c}");
    }
    let num = |x: &Value| x.as_f64().unwrap() as f32;
    for c in sh["lighting"].as_array().unwrap() {
        let k = &c["lighting"];
        let k = Lighting {
            ambient: num(&k["ambient"]),
            diffuse: num(&k["diffuse"]),
            specular: num(&k["specular"]),
            specular_power: num(&k["specular_power"]),
            two_sided: k["two_sided"].as_bool().unwrap(),
        };
        let got = shade(arr(&c["color"], num), arr(&c["normal"], num), arr(&c["light"], num), arr(&c["view"], num), &k);
        let want: [f32; 3] = arr(&c["output"], num);
        for (g, w) in got.iter().zip(want) {
            // powf may round differently from the double-precision reference (golden/README.md).
            assert!((g - w).abs() <= 2e-6 * w.abs().max(1.0), "lighting {c}: {got:?} against {want:?}");
        }
    }
}
