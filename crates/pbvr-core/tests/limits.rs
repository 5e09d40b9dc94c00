//! Every limit a scene can run into (`pbvr_core::limits`), one test each: a scene asking
//! past it is refused by the step every front end takes (`SceneSpec::parse`,
//! `SceneSpec::complete`, `Overrides::apply`, or `limits::check_for` with a backend's
//! capabilities), with a message naming the limit, and before anything of the size asked
//! for is allocated (the most bytes live at once while refusing stays under 1 MiB).

mod common;
use common::alloc::{peak_during, serial, Counting};

use pbvr_core::backend::{Capabilities, KeyPacking};
use pbvr_core::limits::{self, MAX_ENSEMBLES, MAX_IMAGE_SIDE, MAX_LAYERS, MAX_PARTICLES, MAX_SUBPIXEL_LEVEL};
use pbvr_core::scene::SceneSpec;
use pbvr_core::{Mesh, MeshArrays, Overrides, Scene};
use std::path::Path;

#[global_allocator]
static A: Counting = Counting;

/// What refusing may allocate: messages and the scene itself, nothing of the buffers' size.
const REFUSAL_BYTES: usize = 1 << 20;

fn mesh() -> Mesh {
    let pts = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let a = MeshArrays::tetrahedra(pts, vec![[0, 1, 2, 3]]).with_point_field("f", 1, vec![0.0, 1.0, 2.0, 3.0]);
    pbvr_core::from_arrays(a).unwrap().mesh
}

/// A scene of `image` and `pbvr` blocks (JSON), completed against the tetrahedron.
fn complete(image: &str, pbvr: &str) -> pbvr_core::Result<Scene> {
    let text = format!(r#"{{"field": "f", "image": {image}, "pbvr": {pbvr}}}"#);
    let spec = SceneSpec::parse(&text, Path::new("."))?;
    Ok(spec.complete(&mesh(), 1, None)?.0)
}

/// Runs `f`, which must fail with a message containing every one of `words`, within
/// [`REFUSAL_BYTES`].
fn refused<T: std::fmt::Debug>(what: &str, words: &[&str], f: impl FnOnce() -> pbvr_core::Result<T>) {
    // A scene completed first, outside the measurement: its default colour map is built once
    // per process (a table of presets, about 2 MiB), which is no cost of refusing.
    complete(r#"{"width": 8, "height": 8}"#, "{}").unwrap();
    let (r, peak) = peak_during(f);
    let e = r.expect_err(what).to_string();
    for w in words {
        assert!(e.contains(w), "{what}: '{w}' not in: {e}");
    }
    assert!(peak < REFUSAL_BYTES, "{what}: {peak} bytes live while refusing");
}

#[test]
fn image_side() {
    let _alone = serial();
    let side = MAX_IMAGE_SIDE + 1;
    refused("image.width", &["image.width", "16384"], || {
        complete(&format!(r#"{{"width": {side}, "height": 8}}"#), "{}")
    });
    refused("--size", &["size", "16384"], || {
        let mut s = complete(r#"{"width": 8, "height": 8}"#, "{}")?;
        Overrides { size: Some((8, side)), ..Default::default() }.apply(&mut s)
    });
    refused("--size for a scene to complete", &["16384"], || {
        Overrides { size: Some((side, 8)), ..Default::default() }.checked_size()
    });
    // At the limit: accepted (a 16384 x 1 image at level 1 is small).
    complete(&format!(r#"{{"width": {MAX_IMAGE_SIDE}, "height": 1}}"#), r#"{"subpixel_level": 1}"#).unwrap();
}

#[test]
fn subpixel_level() {
    let _alone = serial();
    let l = MAX_SUBPIXEL_LEVEL + 1;
    refused("pbvr.subpixel_level", &["pbvr.subpixel_level"], || {
        complete(r#"{"width": 8, "height": 8}"#, &format!(r#"{{"subpixel_level": {l}}}"#))
    });
    refused("--subpixel-level", &["subpixel_level"], || {
        let mut s = complete(r#"{"width": 8, "height": 8}"#, "{}")?;
        Overrides { subpixel_level: Some(l), ..Default::default() }.apply(&mut s)
    });
}

#[test]
fn layers() {
    let _alone = serial();
    let k = MAX_LAYERS + 1;
    refused("pbvr.layers", &["pbvr.layers"], || {
        complete(r#"{"width": 8, "height": 8}"#, &format!(r#"{{"layers": {k}}}"#))
    });
    refused("--layers", &["layers"], || {
        let mut s = complete(r#"{"width": 8, "height": 8}"#, "{}")?;
        Overrides { layers: Some(k), ..Default::default() }.apply(&mut s)
    });
}

#[test]
fn ensembles() {
    let _alone = serial();
    let r = MAX_ENSEMBLES + 1;
    refused("pbvr.ensembles", &["pbvr.ensembles"], || {
        complete(r#"{"width": 8, "height": 8}"#, &format!(r#"{{"ensembles": {r}}}"#))
    });
    refused("--ensembles", &["ensembles"], || {
        let mut s = complete(r#"{"width": 8, "height": 8}"#, "{}")?;
        Overrides { ensembles: Some(r), ..Default::default() }.apply(&mut s)
    });
}

#[test]
fn particles() {
    let _alone = serial();
    let p = MAX_PARTICLES + 1;
    refused("pbvr.particles", &["pbvr.particles"], || {
        complete(r#"{"width": 8, "height": 8}"#, &format!(r#"{{"particles": {p}}}"#))
    });
    refused("--particles", &["particles"], || {
        let mut s = complete(r#"{"width": 8, "height": 8}"#, "{}")?;
        Overrides { particles: Some(p), ..Default::default() }.apply(&mut s)
    });
}

#[test]
fn subpixel_buffer_bytes() {
    let _alone = serial();
    // 16384 x 16384 pixels at level 16: 512 GiB of keys; every knob within its own range.
    let im = format!(r#"{{"width": {MAX_IMAGE_SIDE}, "height": {MAX_IMAGE_SIDE}}}"#);
    refused("scene", &["subpixel buffer", "GiB"], || complete(&im, r#"{"subpixel_level": 16}"#));
    refused("--subpixel-level", &["subpixel buffer", "GiB"], || {
        let mut s = complete(&im, r#"{"subpixel_level": 1}"#)?;
        Overrides { subpixel_level: Some(16), ..Default::default() }.apply(&mut s)
    });
    // The largest buffer allowed passes (4096 x 2048 pixels at level 8: 2^23 pixels x 64
    // subpixels x 8 B = 2^32 B, exactly 4 GiB), one pixel row more does not.
    assert_eq!(4096u64 * 2048 * 64 * 8, limits::MAX_BUFFER_BYTES);
    assert_eq!(limits::buffer_bytes(4096, 2048, 8), limits::MAX_BUFFER_BYTES);
    complete(r#"{"width": 4096, "height": 2048}"#, r#"{"subpixel_level": 8}"#).unwrap();
    refused("one row past 4 GiB", &["subpixel buffer"], || {
        complete(r#"{"width": 4096, "height": 2049}"#, r#"{"subpixel_level": 8}"#)
    });
}

#[test]
fn layer_buffer_bytes() {
    let _alone = serial();
    // 4096 x 4096 at level 4 is 2 GiB of keys (allowed), 8 layers of it 16 GiB (not).
    let im = r#"{"width": 4096, "height": 4096}"#;
    complete(im, r#"{"subpixel_level": 4, "layers": 1}"#).unwrap();
    refused("scene", &["layer buffer", "8 layers"], || complete(im, r#"{"subpixel_level": 4, "layers": 8}"#));
    refused("--layers", &["layer buffer"], || {
        let mut s = complete(im, r#"{"subpixel_level": 4}"#)?;
        Overrides { layers: Some(8), ..Default::default() }.apply(&mut s)
    });
}

/// The capabilities of a device whose largest storage binding is `bytes` and that draws at
/// most `layers` layers.
fn device(bytes: u64, layers: u32) -> Capabilities {
    Capabilities {
        name: "gpu".into(),
        device: "a small device".into(),
        threads: 0,
        key_packing: KeyPacking::U64,
        max_buffer_bytes: bytes,
        max_layers: layers,
        notes: Vec::new(),
    }
}

#[test]
fn gpu_binding_size_and_layers() {
    let _alone = serial();
    // 2048 x 2048 at level 3: 288 MiB of keys, past a 128 MiB binding; fine on the CPU.
    let s = complete(r#"{"width": 2048, "height": 2048}"#, r#"{"subpixel_level": 3}"#).unwrap();
    refused("binding", &["subpixel buffer", "gpu backend", "a small device"], || {
        limits::check_for(&s, &device(128 << 20, MAX_LAYERS))
    });
    limits::check_for(&s, &device(512 << 20, MAX_LAYERS)).unwrap();
    let s = complete(r#"{"width": 64, "height": 64}"#, r#"{"layers": 9}"#).unwrap();
    refused("device layers", &["layers", "1..=8"], || limits::check_for(&s, &device(1 << 30, 8)));
}

#[test]
fn a_complete_scene_file_is_checked_too() {
    let _alone = serial();
    let text = r#"{"mesh": "m.vtu", "field": "f",
      "camera": {"position": [0,0,5], "focal_point": [0,0,0], "view_angle": 30},
      "image": {"width": 16384, "height": 16384},
      "transfer_function": {"range": [0, 1], "rgb_points": [0, 0,0,1, 1, 1,0,0],
         "opacity_points": [0, 0, 1, 0.5], "unit_distance": 1},
      "pbvr": {"subpixel_level": 16}}"#;
    refused("Scene::parse", &["subpixel buffer"], || Scene::parse(text, Path::new(".")));
}
