//! Derived fields (`derived_fields`, pbvr_core::derive): the values at every vertex against the
//! same formula computed here from the mesh's arrays, cell/point rules, errors that name the
//! key and the character, the scene's round trip, and a render of a derived field that equals
//! the render of the same values loaded as a field.

use pbvr_core::derive::{apply, DerivedFields};
use pbvr_core::scene::{defaults, SceneSpec};
use pbvr_core::{Field, Location, Mesh, Picture};
use std::path::Path;

fn rfa() -> Mesh {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets/rfa.vtu");
    pbvr_core::load(&p).unwrap().mesh
}

fn d(pairs: &[(&str, &str)]) -> DerivedFields {
    pairs.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect()
}

fn values<'a>(m: &'a Mesh, name: &str) -> &'a Field {
    m.fields.iter().find(|f| f.name == name).unwrap()
}

#[test]
fn derived_values_equal_the_formula_at_every_vertex() {
    let mut m = rfa();
    let t: Vec<f64> = values(&m, "temperature").values.iter().map(|&v| v as f64).collect();
    let dmg: Vec<f64> = values(&m, "damage").values.iter().map(|&v| v as f64).collect();
    // Out of order on purpose: `q` reads `k`, defined after it.
    apply(
        &mut m,
        &d(&[
            ("q", "0.5 * (temperature - t0)^2 / k + sqrt(damage) * -pi"),
            ("t0", "37"),
            ("k", "max(damage, 0.25) * 2 + atan2(1, 2) - log10(100) + ln(e)"),
        ]),
    )
    .unwrap();
    let q = values(&m, "q");
    assert_eq!(q.location, Location::Point);
    assert_eq!(q.values.len(), t.len());
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for i in 0..t.len() {
        // A derived field read by another is read as stored: in f32.
        let k = (dmg[i].max(0.25) * 2.0 + 1f64.atan2(2.0) - 2.0 + 1.0) as f32 as f64;
        let want = 0.5 * (t[i] - 37.0) * (t[i] - 37.0) / k + dmg[i].sqrt() * -std::f64::consts::PI;
        assert_eq!(q.values[i], want as f32, "vertex {i}");
        lo = lo.min(want);
        hi = hi.max(want);
    }
    assert_eq!((q.min, q.max), (lo, hi));
    assert_eq!(values(&m, "t0").min, 37.0);
    assert_eq!(values(&m, "t0").max, 37.0);
}

#[test]
fn vector_components_and_cells() {
    // One tetrahedron with a point vector and a cell scalar.
    let pts = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let v = Field::from_f64("v", Location::Point, 3, &[3.0, 4.0, 0.0, 1.0, 2.0, 2.0, 0.0, 0.0, 1.0, 6.0, 8.0, 0.0]);
    let c = Field::from_f64("c", Location::Cell, 1, &[5.0]);
    let mut m = Mesh::new(pts, vec![[0, 1, 2, 3]], vec![v, c]).unwrap();
    apply(&mut m, &d(&[("speed", "sqrt(v_X^2 + v_Y^2 + v_Z^2)"), ("c2", "c * 2"), ("mix", "v_magnitude + c")]))
        .unwrap();
    assert_eq!(values(&m, "speed").values, vec![5.0, 3.0, 1.0, 10.0]);
    let c2 = values(&m, "c2");
    assert_eq!((c2.location, c2.values.clone()), (Location::Cell, vec![10.0]));
    // A cell field beside a point field is averaged to the points (one cell: its value).
    let mix = values(&m, "mix");
    assert_eq!((mix.location, mix.values.clone()), (Location::Point, vec![10.0, 8.0, 6.0, 15.0]));
    // Non-finite results are counted like a file's.
    apply(&mut m, &d(&[("bad", "sqrt(v_X - 2)")])).unwrap();
    let bad = values(&m, "bad");
    assert_eq!(bad.nonfinite, 2);
    // The earlier derived fields are gone (not asked for any more); loaded ones stay.
    assert!(m.fields.iter().all(|f| f.name != "speed"));
    assert_eq!(m.fields.iter().filter(|f| f.expression.is_none()).count(), 2);
}

#[test]
fn bad_expressions_name_the_key_and_the_position() {
    let m = rfa();
    let cases: &[(&str, &str, &str)] = &[
        ("q", "0.5 * (p - 3))", "derived_fields.q: at character 14"),
        ("q", "temperature +", "derived_fields.q: at character 14"),
        ("q", "temperature + tempreature", "derived_fields.q: at character 15: no field named 'tempreature'"),
        ("q", "sqr(damage)", "derived_fields.q: at character 1: unknown function 'sqr'"),
        ("temperature", "1", "derived_fields.temperature: the mesh already has a field"),
        ("a", "a + 1", "derived_fields.a: refers to itself: a -> a"),
    ];
    for (name, text, want) in cases {
        let mut mm = m.clone();
        let e = apply(&mut mm, &d(&[(name, text)])).unwrap_err().to_string();
        assert!(e.contains(want), "{text}: {e}");
    }
    // In a scene file the syntax is checked when it is parsed, before any mesh is read.
    let e = SceneSpec::parse(r#"{"derived_fields": {"q": "1 + * 2"}}"#, Path::new(".")).unwrap_err().to_string();
    assert!(e.contains("derived_fields.q: at character 5"), "{e}");
    let e = SceneSpec::parse(r#"{"derived_fields": {"q": [1]}}"#, Path::new(".")).unwrap_err().to_string();
    assert!(e.contains("derived_fields.q:"), "{e}");
}

#[test]
fn a_derived_field_renders_like_the_same_values_loaded() {
    let mut m = rfa();
    let t: Vec<f64> = values(&m, "temperature").values.iter().map(|&v| 100.0 - v as f64).collect();
    let spec = SceneSpec::parse(
        r#"{"field": "cool", "derived_fields": {"cool": "100 - temperature"},
            "image": {"width": 96, "height": 64}, "pbvr": {"particles": 200000}}"#,
        Path::new("."),
    )
    .unwrap();
    apply(&mut m, &spec.derived_fields).unwrap();
    let (scene, _) = spec.complete(&m, m.tets.len(), None).unwrap();
    let (a, _) = pbvr_core::render(&m, &scene, &Default::default()).unwrap();

    let mut loaded = rfa();
    loaded.fields.push(Field::from_f64("cool", Location::Point, 1, &t));
    let mut plain = scene.clone();
    plain.derived_fields.clear();
    let (b, _) = pbvr_core::render(&loaded, &plain, &Default::default()).unwrap();
    let same = |p: &Picture, q: &Picture| p.pixels.iter().zip(&q.pixels).all(|(x, y)| x == y);
    assert!(same(&a, &b), "the derived field's picture differs from the loaded field's");
    assert!(a.pixels.iter().any(|c| c.iter().any(|&v| v > 0.05)), "the picture is empty");

    // The saved scene carries the block, and reads back to the same scene.
    let text = defaults::to_json_text(&scene, "rfa.vtu");
    assert!(text.contains("\"derived_fields\": {\"cool\":\"100 - temperature\"}"), "{text}");
    let back = SceneSpec::parse(&text, Path::new(".")).unwrap();
    assert_eq!(back.derived_fields, scene.derived_fields);
}

#[test]
fn a_new_expression_gets_new_values_and_an_error_changes_nothing() {
    let mut m = rfa();
    apply(&mut m, &d(&[("a", "temperature * 2"), ("b", "a + 1")])).unwrap();
    let ptr = |m: &Mesh, n: &str| values(m, n).values.as_ptr() as usize;
    let (a0, b0) = (ptr(&m, "a"), ptr(&m, "b"));
    // Unchanged: kept as it is (not evaluated again).
    apply(&mut m, &d(&[("a", "temperature * 2"), ("b", "a + 1")])).unwrap();
    assert_eq!((ptr(&m, "a"), ptr(&m, "b")), (a0, b0));
    // `a` changes, so `b` (which reads it) is evaluated again; both at new addresses.
    apply(&mut m, &d(&[("a", "temperature * 3"), ("b", "a + 1")])).unwrap();
    assert_ne!(ptr(&m, "a"), a0);
    assert_ne!(ptr(&m, "b"), b0);
    let t = values(&m, "temperature").values.clone();
    assert!(values(&m, "b").values.iter().zip(&t).all(|(&b, &t)| b == ((t as f64 * 3.0) as f32 as f64 + 1.0) as f32));
    // A failing call leaves the fields as they were.
    let before: Vec<(String, Option<String>, Vec<f32>)> =
        m.fields.iter().map(|f| (f.name.clone(), f.expression.clone(), f.values.clone())).collect();
    assert!(apply(&mut m, &d(&[("a", "temperature * 4"), ("b", "a + nope")])).is_err());
    let mut after: Vec<(String, Option<String>, Vec<f32>)> =
        m.fields.iter().map(|f| (f.name.clone(), f.expression.clone(), f.values.clone())).collect();
    let mut before = before;
    before.sort_by(|x, y| x.0.cmp(&y.0));
    after.sort_by(|x, y| x.0.cmp(&y.0));
    assert!(before == after, "the fields changed on an error");
}
