//! `pbvr movie`: a 36-frame orbit of fighter as GIF and MP4, their frame count and size read
//! back by `ffprobe` (the test command installs ffmpeg; a missing ffprobe fails here); a frame
//! of an orbit written as PNGs equals `pbvr render` of the scene with the camera turned by
//! hand; a series plays its steps across the frames; a bad output name and a missing field are
//! refused before anything is drawn.

use std::path::Path;
use std::process::Command;

mod common;
use common::{ok, pbvr, tmp, DATA};

/// (frames, width, height) of a video's first stream, as ffprobe decodes it.
fn probe(path: &Path) -> (u64, u64, u64) {
    let o = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=nb_read_frames,width,height", "-of", "json"])
        .arg(path)
        .output()
        .expect("ffprobe is not on PATH: scripts/test.sh installs ffmpeg (apt-get install ffmpeg)");
    assert!(o.status.success(), "ffprobe {}: {}", path.display(), String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = &v["streams"][0];
    let n = |k: &str| s[k].as_u64().or_else(|| s[k].as_str().and_then(|t| t.parse().ok())).unwrap();
    (n("nb_read_frames"), n("width"), n("height"))
}

#[test]
fn fighter_orbit_as_gif_and_mp4() {
    let fighter = format!("{DATA}/fighter.vtu");
    assert!(Path::new(&fighter).is_file(), "test data missing: {fighter}");
    let d = tmp("movie-fighter");
    for name in ["orbit.gif", "orbit.mp4"] {
        let out = d.join(name);
        let json = ok(&[
            "movie",
            &fighter,
            "-o",
            out.to_str().unwrap(),
            "--orbit",
            "360",
            "--frames",
            "36",
            "--size",
            "160x120",
            "--particles",
            "1000000",
            "--json",
        ]);
        let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
        assert_eq!(v["written"], 36, "{json}");
        assert_eq!(probe(&out), (36, 160, 120), "{name}");
    }
}

#[test]
fn an_orbit_frame_is_the_render_of_the_turned_camera() {
    let rfa = format!("{DATA}/rfa.vtu");
    let d = tmp("movie-frames");
    let scene = d.join("scene.json");
    let frames = d.join("frames/");
    ok(&[
        "movie",
        &rfa,
        "-o",
        frames.to_str().unwrap(),
        "--frames",
        "12",
        "--orbit",
        "360",
        "--size",
        "120x90",
        "--particles",
        "400000",
        "--save-scene",
        scene.to_str().unwrap(),
    ]);
    let n = std::fs::read_dir(&frames).unwrap().count();
    assert_eq!(n, 12);
    // Frame 3 is turned by 90° about view-up (+y for the reset camera, which looks down -z):
    // the eye moves from +z of the focal point to +x of it.
    let mut s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    let cam = &s["camera"];
    let p: Vec<f64> = cam["position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let f: Vec<f64> = cam["focal_point"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(cam["view_up"], serde_json::json!([0.0, 1.0, 0.0]));
    let dz = p[2] - f[2];
    s["camera"]["position"] = serde_json::json!([f[0] + dz, p[1], f[2] - (p[0] - f[0])]);
    s["mesh"] = serde_json::json!(rfa);
    let turned = d.join("turned.json");
    std::fs::write(&turned, s.to_string()).unwrap();
    let alone = d.join("alone.png");
    ok(&["render", turned.to_str().unwrap(), "-o", alone.to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_str(&ok(&[
        "compare",
        "--json",
        frames.join("frame_0003.png").to_str().unwrap(),
        alone.to_str().unwrap(),
    ]))
    .unwrap();
    assert!(v["within_2"].as_f64().unwrap() >= 0.99, "{v}");
    // And it is not frame 0's picture.
    let v0: serde_json::Value = serde_json::from_str(&ok(&[
        "compare",
        "--json",
        frames.join("frame_0000.png").to_str().unwrap(),
        alone.to_str().unwrap(),
    ]))
    .unwrap();
    assert!(v0["within_2"].as_f64().unwrap() < 0.99, "{v0}");
}

#[test]
fn a_series_plays_across_the_frames() {
    let pvd = format!("{DATA}/fixtures/cube_series.pvd");
    let d = tmp("movie-series");
    let out = d.join("s.gif");
    let json = ok(&["movie", &pvd, "-o", out.to_str().unwrap(), "--frames", "6", "--size", "64x48", "--json"]);
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    assert_eq!((v["written"].as_u64(), v["series_steps"].as_u64(), v["orbit"].as_f64()), (Some(6), Some(3), Some(0.0)));
    assert_eq!(probe(&out), (6, 64, 48));
    for (args, want) in [
        (vec!["movie", pvd.as_str(), "-o", "/tmp/x.avi"], ".gif, .mp4"),
        (vec!["movie", pvd.as_str(), "-o", "/tmp/x.gif", "--field", "nope"], "nope"),
        (vec!["movie", pvd.as_str(), "-o", "/tmp/x.gif", "--frames", "0"], "--frames"),
    ] {
        let o = pbvr(&args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && e.contains(want), "{args:?}: {e}");
    }
}
