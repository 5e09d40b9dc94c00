//! `pbvr render` of a `.pvd` series: `--time all --range all` writes one PNG per step, every
//! step at the union of the steps' ranges (read here from `pbvr info` of each file), each
//! matching a separate `pbvr render` of that step's file with the saved scene; `--time N` and
//! `t=VALUE` pick one step; a missing pattern, a step out of range and a time no step has are
//! refused.

use std::path::Path;

mod common;
use common::{ok, pbvr, tmp, DATA};

fn within_2(a: &Path, b: &Path) -> f64 {
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["compare", "--json", a.to_str().unwrap(), b.to_str().unwrap()])).unwrap();
    v["within_2"].as_f64().unwrap()
}

#[test]
fn every_step_at_the_union_of_the_ranges() {
    let pvd = format!("{DATA}/fixtures/cube_series.pvd");
    assert!(Path::new(&pvd).is_file(), "test data missing: {pvd}");
    let steps: Vec<String> = (0..3).map(|i| format!("{DATA}/fixtures/cube_series_00{i}.vtu")).collect();
    // The union of the steps' ranges, from pbvr info of each file.
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &steps {
        let v: serde_json::Value = serde_json::from_str(&ok(&["info", "--json", s])).unwrap();
        lo = lo.min(v["fields"][0]["min"].as_f64().unwrap());
        hi = hi.max(v["fields"][0]["max"].as_f64().unwrap());
    }
    let d = tmp("series-all");
    // The pattern's folder is made when missing.
    let pattern = d.join("frames/step_%03d.png");
    let scene = d.join("scene.json");
    let out = ok(&[
        "render",
        &pvd,
        "-o",
        pattern.to_str().unwrap(),
        "--time",
        "all",
        "--range",
        "all",
        "--size",
        "160x120",
        "--particles",
        "300000",
        "--json",
        "--save-scene",
        scene.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["steps"].as_array().unwrap().len(), 3);
    assert_eq!(v["written"], 3);
    assert_eq!(v["range"], serde_json::json!([lo, hi]));
    let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    assert_eq!(saved["transfer_function"]["range"], serde_json::json!([lo, hi]));
    for (i, s) in steps.iter().enumerate() {
        let png = d.join(format!("frames/step_{i:03}.png"));
        assert!(png.is_file(), "{} missing", png.display());
        assert_eq!(v["steps"][i]["step"], i);
        // The same scene on the step's own file, rendered on its own.
        let mut one = saved.clone();
        one["mesh"] = serde_json::json!(s);
        let one_scene = d.join(format!("one_{i}.json"));
        std::fs::write(&one_scene, one.to_string()).unwrap();
        let alone = d.join(format!("alone_{i}.png"));
        ok(&["render", one_scene.to_str().unwrap(), "-o", alone.to_str().unwrap()]);
        let w = within_2(&png, &alone);
        assert!(w >= 0.99, "step {i}: {w} of pixels within 2/255");
    }
    // The steps differ (the field grows): not one picture three times.
    assert!(within_2(&d.join("frames/step_000.png"), &d.join("frames/step_002.png")) < 0.99);
}

#[test]
fn one_step_by_index_or_time_and_clear_refusals() {
    let pvd = format!("{DATA}/fixtures/cube_series.pvd");
    let d = tmp("series-one");
    let pattern = d.join("s_%d.png");
    ok(&["render", &pvd, "-o", pattern.to_str().unwrap(), "--time", "t=0.5", "--size", "64x48"]);
    assert!(d.join("s_1.png").is_file() && !d.join("s_0.png").exists());
    ok(&["render", &pvd, "-o", pattern.to_str().unwrap(), "--time", "2", "--size", "64x48"]);
    assert!(d.join("s_2.png").is_file());
    // The default range of a series is the first drawn step's: step 2's own [2, 8].
    let scene = d.join("s.json");
    ok(&[
        "render",
        &pvd,
        "-o",
        d.join("x.png").to_str().unwrap(),
        "--time",
        "2",
        "--save-scene",
        scene.to_str().unwrap(),
    ]);
    let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    assert_eq!(saved["transfer_function"]["range"], serde_json::json!([2.0, 8.0]));
    let refusals: &[(&[&str], &str)] = &[
        (&["--time", "all", "-o", "/tmp/no_pattern.png"], "need a name pattern"),
        (&["--time", "7", "-o", "/tmp/x.png"], "the series has 3 steps"),
        (&["--time", "t=0.25", "-o", "/tmp/x.png"], "no step has that time"),
        (&["--time", "later", "-o", "/tmp/x.png"], "--time"),
    ];
    for (args, want) in refusals {
        let mut all = vec!["render", pvd.as_str()];
        all.extend_from_slice(args);
        let o = pbvr(&all);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && e.contains(want), "{args:?}: {e}");
    }
    let o = pbvr(&["render", &format!("{DATA}/fixtures/cube_series_000.vtu"), "--time", "1", "-o", "/tmp/x.png"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a series"));
}
