//! Colour-map presets: ParaView's whole preset list (`ColorMaps.json` of
//! ParaView, bundled as `paraview_presets.json`, BSD-3-Clause, see
//! `paraview_presets.LICENSE.txt`) by their ParaView names, case-insensitive,
//! and import of ParaView preset JSON files, one preset picked by name.
//! ParaView interpolates a preset in its `ColorSpace` (RGB, HSV, Lab,
//! Diverging, Step); since a transfer function here is linear in RGB, presets
//! in the other spaces are sampled into enough RGB points that RGB
//! interpolation reproduces vtkColorTransferFunction's colours (tested against
//! VTK's own values).

use crate::error::{Error, Result};
use serde_json::Value;
use std::path::Path;
use std::sync::OnceLock;

/// ParaView's preset list, minified (only presets with `RGBPoints`).
const PARAVIEW_PRESETS: &str = include_str!("paraview_presets.json");

/// Names of older ParaView releases (≤ 5.10) and of the scene format that still resolve.
const ALIASES: &[(&str, &str)] = &[
    ("Viridis (matplotlib)", "Viridis"),
    ("Inferno (matplotlib)", "Inferno"),
    ("Magma (matplotlib)", "Magma"),
    ("Plasma (matplotlib)", "Plasma"),
    ("Cividis (matplotlib)", "Cividis"),
    ("Gray", "Grayscale"),
    ("Greys", "Grayscale"),
    ("Rainbow", "Blue to Red Rainbow"),
    ("Coolwarm", "Cool to Warm"),
];

/// The name of ParaView's default colour map (ParaView 6: "Fast", in Lab space).
pub const DEFAULT_PRESET: &str = "Fast";

/// A colour map: `(x in 0..1, rgb)` points, linear in RGB between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Preset {
    /// ParaView's name (or the `Name` in an imported file).
    pub name: String,
    /// ParaView's `ColorSpace` the points were sampled from.
    pub color_space: String,
    /// Points on [0, 1].
    pub points: Vec<(f64, [f64; 3])>,
}

impl Preset {
    /// The points mapped onto `range`.
    pub fn scaled_to(&self, range: [f64; 2]) -> Vec<(f64, [f64; 3])> {
        scale_points(&self.points, range)
    }
}

/// Maps points given on [0, 1] onto `range`.
pub fn scale_points(points: &[(f64, [f64; 3])], range: [f64; 2]) -> Vec<(f64, [f64; 3])> {
    points.iter().map(|&(x, c)| (range[0] + x * (range[1] - range[0]), c)).collect()
}

fn bundled() -> &'static [Preset] {
    static ALL: OnceLock<Vec<Preset>> = OnceLock::new();
    ALL.get_or_init(|| {
        // The bundled file is checked by the tests; a parse failure here would be a build defect.
        parse_paraview(PARAVIEW_PRESETS, "paraview_presets.json").unwrap_or_default()
    })
}

/// Every bundled preset name, in ParaView's order.
pub fn names() -> Vec<&'static str> {
    bundled().iter().map(|p| p.name.as_str()).collect()
}

/// Finds a bundled preset by its ParaView name, case-insensitive (older names
/// such as "Viridis (matplotlib)" too).
pub fn lookup(name: &str) -> Option<Preset> {
    find_in(bundled(), name).or_else(|| {
        let a = ALIASES.iter().find(|(a, _)| a.eq_ignore_ascii_case(name.trim()))?;
        find_in(bundled(), a.1)
    })
}

fn find_in(list: &[Preset], name: &str) -> Option<Preset> {
    let n = name.trim();
    list.iter().find(|p| p.name.eq_ignore_ascii_case(n)).cloned()
}

/// A few names close to `name` (same first letters, or containing it), for error messages.
fn suggestions(list: &[&str], name: &str) -> String {
    let low = name.to_ascii_lowercase();
    let near: Vec<&str> = list
        .iter()
        .copied()
        .filter(|n| {
            let l = n.to_ascii_lowercase();
            l.contains(&low) || low.contains(&l) || l.get(..3) == low.get(..3)
        })
        .take(8)
        .collect();
    if near.is_empty() {
        format!("{} presets, e.g. {}", list.len(), list.iter().take(8).copied().collect::<Vec<_>>().join(", "))
    } else {
        format!("close: {}", near.join(", "))
    }
}

/// Resolves a scene's `colormap` value: a preset name, `"FILE.json"` (its first
/// preset), `"FILE.json:Name"`, or `{"file": "FILE.json", "name": "Name"}`; files
/// are relative to `base`. Errors name `key`.
pub fn resolve_colormap(v: &Value, base: &Path, key: &str) -> Result<super::ColormapRef> {
    let (file, name): (Option<&str>, Option<&str>) = match v {
        Value::String(s) => {
            let low = s.to_ascii_lowercase();
            if let Some(i) = low.find(".json:") {
                (Some(&s[..i + 5]), Some(&s[i + 6..]))
            } else if low.ends_with(".json") {
                (Some(s.as_str()), None)
            } else {
                (None, Some(s.as_str()))
            }
        }
        Value::Object(m) => {
            for k in m.keys() {
                if k != "file" && k != "name" {
                    return Err(Error::scene(&format!("{key}.{k}"), "unknown key (allowed: file, name)"));
                }
            }
            let f = m
                .get("file")
                .map(|f| f.as_str().ok_or_else(|| Error::scene(&format!("{key}.file"), "must be a string")));
            let n = m
                .get("name")
                .map(|n| n.as_str().ok_or_else(|| Error::scene(&format!("{key}.name"), "must be a string")));
            let f = f.transpose()?;
            let n = n.transpose()?;
            if f.is_none() && n.is_none() {
                return Err(Error::scene(key, "needs \"file\" and/or \"name\""));
            }
            (f, n)
        }
        _ => return Err(Error::scene(key, "must be a preset name, \"FILE.json[:Name]\" or {\"file\", \"name\"}")),
    };
    let text = match (file, name) {
        (Some(f), n) => {
            let path = base.join(f);
            let list = load_paraview(&path).map_err(|e| Error::scene(key, format!("cannot import '{f}': {e}")))?;
            let p = match n {
                None => list[0].clone(),
                Some(n) => find_in(&list, n).ok_or_else(|| {
                    let names: Vec<&str> = list.iter().map(|p| p.name.as_str()).collect();
                    Error::scene(key, format!("'{f}' has no preset named '{n}' ({})", suggestions(&names, n)))
                })?,
            };
            (format!("{}:{}", f, p.name), p.points)
        }
        (None, Some(n)) => {
            let p = lookup(n).ok_or_else(|| {
                Error::scene(
                    key,
                    format!("unknown preset '{n}' ({}; or a ParaView .json file)", suggestions(&names(), n)),
                )
            })?;
            (p.name, p.points)
        }
        (None, None) => return Err(Error::scene(key, "empty")),
    };
    Ok(super::ColormapRef { name: text.0, points: text.1 })
}

/// HSV (h, s, v in 0..1) to RGB.
pub fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [f64; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let i = h6.floor();
    let f = h6 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match i as u32 % 6 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

/// RGB (0..1) to HSV (0..1).
pub fn rgb_to_hsv(c: [f64; 3]) -> [f64; 3] {
    let max = c[0].max(c[1]).max(c[2]);
    let min = c[0].min(c[1]).min(c[2]);
    let d = max - min;
    let h = if d <= 0.0 {
        0.0
    } else if max == c[0] {
        ((c[1] - c[2]) / d).rem_euclid(6.0) / 6.0
    } else if max == c[1] {
        ((c[2] - c[0]) / d + 2.0) / 6.0
    } else {
        ((c[0] - c[1]) / d + 4.0) / 6.0
    };
    [h, if max > 0.0 { d / max } else { 0.0 }, max]
}

/// Resamples points that are to be interpolated in HSV (ParaView's default HSVWrap = 0:
/// hue linear, no wrap) into `n` evenly spaced RGB points.
pub fn hsv_resample(points: &[(f64, [f64; 3])], n: usize) -> Vec<(f64, [f64; 3])> {
    let (lo, hi) = (points[0].0, points[points.len() - 1].0);
    (0..n)
        .map(|i| {
            let x = lo + (hi - lo) * i as f64 / (n - 1).max(1) as f64;
            let k = points.partition_point(|p| p.0 <= x).clamp(1, points.len().max(2) - 1);
            let (a, b) = (points[k - 1], points[k.min(points.len() - 1)]);
            let t = if b.0 > a.0 { ((x - a.0) / (b.0 - a.0)).clamp(0.0, 1.0) } else { 0.0 };
            let (ha, hb) = (rgb_to_hsv(a.1), rgb_to_hsv(b.1));
            let hsv: [f64; 3] = std::array::from_fn(|j| ha[j] + t * (hb[j] - ha[j]));
            (x, hsv_to_rgb(hsv[0], hsv[1], hsv[2]))
        })
        .collect()
}

/// sRGB (0..1) to CIE L*a*b* (D65), as vtkMath::RGBToLab.
pub fn rgb_to_lab(c: [f64; 3]) -> [f64; 3] {
    let lin = |v: f64| if v > 0.04045 { ((v + 0.055) / 1.055).powf(2.4) } else { v / 12.92 };
    let [r, g, b] = c.map(lin);
    let x = r * 0.4124 + g * 0.3576 + b * 0.1805;
    let y = r * 0.2126 + g * 0.7152 + b * 0.0722;
    let z = r * 0.0193 + g * 0.1192 + b * 0.9505;
    let f = |v: f64| if v > 0.008856 { v.cbrt() } else { 7.787 * v + 16.0 / 116.0 };
    let (fx, fy, fz) = (f(x / 0.9505), f(y), f(z / 1.089));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// CIE L*a*b* (D65) to sRGB, as vtkMath::LabToRGB (not clamped).
pub fn lab_to_rgb(lab: [f64; 3]) -> [f64; 3] {
    let fy = (lab[0] + 16.0) / 116.0;
    let fx = lab[1] / 500.0 + fy;
    let fz = fy - lab[2] / 200.0;
    let inv = |v: f64| if v * v * v > 0.008856 { v * v * v } else { (v - 16.0 / 116.0) / 7.787 };
    let (x, y, z) = (0.9505 * inv(fx), inv(fy), 1.089 * inv(fz));
    let r = x * 3.2406 + y * -1.5372 + z * -0.4986;
    let g = x * -0.9689 + y * 1.8758 + z * 0.0415;
    let b = x * 0.0557 + y * -0.2040 + z * 1.0570;
    let gam = |v: f64| if v > 0.0031308 { 1.055 * v.powf(1.0 / 2.4) - 0.055 } else { 12.92 * v };
    [gam(r), gam(g), gam(b)]
}

fn lab_to_msh(l: [f64; 3]) -> [f64; 3] {
    let m = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
    let s = if m > 0.001 { (l[0] / m).acos() } else { 0.0 };
    let h = if s > 0.001 { l[2].atan2(l[1]) } else { 0.0 };
    [m, s, h]
}

fn msh_to_lab(m: [f64; 3]) -> [f64; 3] {
    [m[0] * m[1].cos(), m[0] * m[1].sin() * m[2].cos(), m[0] * m[1].sin() * m[2].sin()]
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let mut d = (a - b).abs();
    while d >= 2.0 * std::f64::consts::PI {
        d -= 2.0 * std::f64::consts::PI;
    }
    if d > std::f64::consts::PI {
        2.0 * std::f64::consts::PI - d
    } else {
        d
    }
}

fn adjust_hue(msh: [f64; 3], unsat_m: f64) -> f64 {
    if msh[0] >= unsat_m - 0.1 {
        return msh[2];
    }
    let spin = msh[1] * (unsat_m * unsat_m - msh[0] * msh[0]).sqrt() / (msh[0] * msh[1].sin());
    if msh[2] > -0.3 * std::f64::consts::PI {
        msh[2] + spin
    } else {
        msh[2] - spin
    }
}

/// Moreland's diverging (Msh) interpolation between two colours at t in 0..1,
/// as vtkColorTransferFunction's Diverging colour space.
pub fn diverging(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    let (mut m1, mut m2) = (lab_to_msh(rgb_to_lab(a)), lab_to_msh(rgb_to_lab(b)));
    let mut s = t;
    if m1[1] > 0.05 && m2[1] > 0.05 && angle_diff(m1[2], m2[2]) > 0.33 * std::f64::consts::PI {
        let mid = m1[0].max(m2[0]).max(88.0);
        if s < 0.5 {
            m2 = [mid, 0.0, 0.0];
            s *= 2.0;
        } else {
            m1 = [mid, 0.0, 0.0];
            s = 2.0 * s - 1.0;
        }
    }
    if m1[1] < 0.05 && m2[1] > 0.05 {
        m1[2] = adjust_hue(m2, m1[0]);
    } else if m2[1] < 0.05 && m1[1] > 0.05 {
        m2[2] = adjust_hue(m1, m2[0]);
    }
    let m: [f64; 3] = std::array::from_fn(|k| (1.0 - s) * m1[k] + s * m2[k]);
    lab_to_rgb(msh_to_lab(m))
}

/// Resamples points interpolated in `space` (ParaView's `ColorSpace`: RGB, HSV,
/// Lab/CIELAB, Diverging, Step) into points that are linear in RGB: each
/// segment is cut into `per_segment` pieces (Step: a jump at each point).
pub fn to_rgb_points(points: &[(f64, [f64; 3])], space: &str, per_segment: usize) -> Vec<(f64, [f64; 3])> {
    let space = space.to_ascii_lowercase();
    if points.len() < 2 || space == "rgb" {
        return points.to_vec();
    }
    if space == "step" {
        // vtkColorTransferFunction's Step: on (x_i, x_{i+1}] the colour of x_{i+1} (the
        // jump sits just after x_i, which keeps its own colour).
        let mut out = vec![points[0]];
        for w in points.windows(2) {
            out.push((w[0].0 + (w[1].0 - w[0].0) * 1e-9, w[1].1));
            out.push((w[1].0, w[1].1));
        }
        return out;
    }
    let n = per_segment.max(1);
    let mut out = Vec::with_capacity((points.len() - 1) * n + 1);
    for w in points.windows(2) {
        let ((x0, a), (x1, b)) = (w[0], w[1]);
        for i in 0..n {
            let t = i as f64 / n as f64;
            let c = match space.as_str() {
                "hsv" => {
                    let (ha, hb) = (rgb_to_hsv(a), rgb_to_hsv(b));
                    let h: [f64; 3] = std::array::from_fn(|j| ha[j] + t * (hb[j] - ha[j]));
                    hsv_to_rgb(h[0], h[1], h[2])
                }
                "diverging" => diverging(a, b, t),
                _ => {
                    // Lab, CIELAB (and anything unknown: ParaView's default space is Lab).
                    let (la, lb) = (rgb_to_lab(a), rgb_to_lab(b));
                    lab_to_rgb(std::array::from_fn(|j| la[j] + t * (lb[j] - la[j])))
                }
            };
            out.push((x0 + t * (x1 - x0), c.map(|v| v.clamp(0.0, 1.0))));
        }
    }
    out.push(points[points.len() - 1]);
    out
}

/// Parses a ParaView colormap preset JSON text (`[{"Name": .., "RGBPoints": [x, r, g, b, ..],
/// "ColorSpace": ..}, ..]`, or one such object; a trailing comma before the closing
/// bracket, as ParaView's own file has, is accepted). Points are normalised to [0, 1]
/// and sampled from their colour space into RGB points; presets without RGB points
/// (indexed colours) are left out.
pub fn parse_paraview(text: &str, file: &str) -> Result<Vec<Preset>> {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            // ParaView's ColorMaps.json ends in "},\n]": retry without a trailing comma.
            let t = text.trim_end();
            let fixed = t.strip_suffix(']').map(|b| format!("{}]", b.trim_end().trim_end_matches(',')));
            match fixed.and_then(|f| serde_json::from_str(&f).ok()) {
                Some(v) => v,
                None => return Err(Error::parse(file, "(json)", format!("not valid JSON: {e}"))),
            }
        }
    };
    let list = match v {
        Value::Array(a) => a,
        o @ Value::Object(_) => vec![o],
        _ => return Err(Error::parse(file, "(json)", "expected an array of presets")),
    };
    let mut out = Vec::new();
    for (i, p) in list.iter().enumerate() {
        let name = p.get("Name").and_then(|n| n.as_str()).unwrap_or("(unnamed)").to_string();
        let Some(pts) = p.get("RGBPoints").and_then(|r| r.as_array()) else {
            continue; // opacity-only or indexed presets carry no RGB points
        };
        let nums: Option<Vec<f64>> = pts.iter().map(|x| x.as_f64().filter(|v| v.is_finite())).collect();
        let section = format!("[{i}] '{name}' RGBPoints");
        let nums = nums.ok_or_else(|| Error::parse(file, &section, "must be finite numbers"))?;
        if nums.is_empty() || nums.len() % 4 != 0 {
            return Err(Error::parse(file, &section, "needs groups of 4 numbers: x, r, g, b"));
        }
        let mut points: Vec<(f64, [f64; 3])> = nums.chunks_exact(4).map(|q| (q[0], [q[1], q[2], q[3]])).collect();
        if points.windows(2).any(|w| !(w[0].0 <= w[1].0)) {
            return Err(Error::parse(file, &section, "x values must be non-decreasing"));
        }
        if points.iter().any(|p| p.1.iter().any(|c| !(0.0..=1.0).contains(c))) {
            return Err(Error::parse(file, &section, "colours must be in 0..1"));
        }
        let (lo, hi) = (points[0].0, points[points.len() - 1].0);
        let span = if hi > lo { hi - lo } else { 1.0 };
        for p in &mut points {
            p.0 = (p.0 - lo) / span;
        }
        let space = p.get("ColorSpace").and_then(|c| c.as_str()).unwrap_or("RGB").to_string();
        // Dense tables (the matplotlib maps, 256 points) need few sub-points; sparse maps more.
        let per_segment = (512 / points.len()).clamp(1, 32);
        let points = to_rgb_points(&points, &space, per_segment);
        out.push(Preset { name, color_space: space, points });
    }
    if out.is_empty() {
        return Err(Error::parse(file, "(json)", "no preset with RGBPoints"));
    }
    Ok(out)
}

/// Largest preset file read, bytes (ParaView's own list of every preset is under 1 MiB).
pub const MAX_PRESET_FILE_BYTES: u64 = 64 << 20;

/// Reads a ParaView colormap preset file (see [`parse_paraview`]): a regular file of at most
/// [`MAX_PRESET_FILE_BYTES`] (a scene may name any path; `/dev/zero` is refused, not read).
pub fn load_paraview(path: &Path) -> Result<Vec<Preset>> {
    let file = path.display().to_string();
    let len = std::fs::metadata(path).map_err(|e| Error::Io { path: path.to_path_buf(), source: e })?.len();
    if len > MAX_PRESET_FILE_BYTES {
        return Err(Error::parse(
            &file,
            "(file)",
            format!("{len} bytes, more than a preset file may be ({MAX_PRESET_FILE_BYTES})"),
        ));
    }
    let bytes = crate::io::read_linked(path)?;
    let text = String::from_utf8(bytes).map_err(|_| Error::parse(&file, "(file)", "not UTF-8 text"))?;
    parse_paraview(&text, &file)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tf::TransferFunction;

    /// Colours from VTK 9.7.2's vtkColorTransferFunction (the class ParaView evaluates its
    /// colour maps with), loaded with each preset's RGBPoints and ColorSpace from ParaView's
    /// ColorMaps.json (Kitware/ParaView 72df957f, HSVWrap off as ParaView's default), at
    /// x = lo + t·(hi − lo).
    type Samples = &'static [(f64, [f64; 3])];
    const VTK: &[(&str, Samples)] = &[
        (
            "Fast",
            &[
                (0.0, [0.0564, 0.0564, 0.47]),
                (0.13, [0.21263, 0.362441, 0.725249]),
                (0.37, [0.554624, 0.842582, 0.936058]),
                (0.5, [0.899499, 0.944669, 0.768665]),
                (0.61, [0.953955, 0.794785, 0.472665]),
                (0.9, [0.727455, 0.268736, 0.146945]),
                (1.0, [0.589998, 0.076755, 0.119476]),
            ],
        ),
        (
            "Turbo",
            &[
                (0.0, [0.18995, 0.07176, 0.23217]),
                (0.13, [0.276706, 0.432862, 0.904156]),
                (0.37, [0.177663, 0.942036, 0.615099]),
                (0.5, [0.638425, 0.99097, 0.236465]),
                (0.61, [0.90275, 0.846737, 0.221207]),
                (0.9, [0.769265, 0.14701, 0.010945]),
                (1.0, [0.4796, 0.01583, 0.01055]),
            ],
        ),
        (
            "Viridis",
            &[
                (0.0, [0.267004, 0.004874, 0.329415]),
                (0.13, [0.277892, 0.181102, 0.487178]),
                (0.37, [0.175323, 0.44261, 0.557726]),
                (0.5, [0.12819, 0.565115, 0.550897]),
                (0.61, [0.14195, 0.667849, 0.512218]),
                (0.9, [0.736144, 0.872705, 0.152868]),
                (1.0, [0.993245, 0.906184, 0.143981]),
            ],
        ),
        (
            "Cool to Warm",
            &[
                (0.0, [0.231373, 0.298039, 0.752941]),
                (0.13, [0.390642, 0.516767, 0.921686]),
                (0.37, [0.715832, 0.809802, 0.978797]),
                (0.5, [0.865006, 0.865021, 0.865006]),
                (0.61, [0.952705, 0.785131, 0.701452]),
                (0.9, [0.842208, 0.32655, 0.266686]),
                (1.0, [0.70588, 0.015813, 0.149021]),
            ],
        ),
        (
            "Blue to Red Rainbow",
            &[
                (0.0, [0.0, 0.0, 1.0]),
                (0.13, [0.0, 0.52, 1.0]),
                (0.37, [0.0, 1.0, 0.52]),
                (0.5, [0.0, 1.0, 0.0]),
                (0.61, [0.44, 1.0, 0.0]),
                (0.9, [1.0, 0.4, 0.0]),
                (1.0, [1.0, 0.0, 0.0]),
            ],
        ),
        (
            "Jet",
            &[
                (0.0, [0.0, 0.0, 0.5625]),
                (0.13, [0.0, 0.074375, 1.0]),
                (0.37, [0.019374, 1.0, 0.980626]),
                (0.5, [0.53125, 1.0, 0.46875]),
                (0.61, [0.964375, 1.0, 0.035625]),
                (0.9, [0.89375, 0.0, 0.0]),
                (1.0, [0.5, 0.0, 0.0]),
            ],
        ),
        (
            "Warm Step",
            &[
                (0.0, [0.47451, 0.090196, 0.090196]),
                (0.13, [0.47451, 0.090196, 0.090196]),
                (0.37, [0.937255, 0.278431, 0.098039]),
                (0.5, [0.937255, 0.278431, 0.098039]),
                (0.61, [0.976471, 0.513725, 0.141176]),
                (0.9, [1.0, 0.898039, 0.023529]),
                (1.0, [1.0, 0.898039, 0.023529]),
            ],
        ),
        (
            "Inferno",
            &[
                (0.0, [0.001462, 0.000466, 0.013866]),
                (0.13, [0.136774, 0.046772, 0.30109]),
                (0.37, [0.530632, 0.131131, 0.417627]),
                (0.5, [0.732797, 0.214366, 0.332057]),
                (0.61, [0.876082, 0.329778, 0.214363]),
                (0.9, [0.965326, 0.840046, 0.267508]),
                (1.0, [0.988362, 0.99839, 0.644935]),
            ],
        ),
    ];

    #[test]
    fn bundled_presets_match_vtk_colour_transfer_function() {
        for (name, samples) in VTK {
            let p = lookup(&name.to_ascii_uppercase()).unwrap_or_else(|| panic!("{name}"));
            let tf = TransferFunction::new([0.0, 1.0], p.points.clone(), vec![(0.0, 1.0)], 1.0).unwrap();
            for &(x, want) in samples.iter() {
                let got = tf.color(x);
                let err = (0..3).map(|k| (got[k] - want[k]).abs()).fold(0.0, f64::max);
                assert!(err < 2.5e-3, "{name} at {x}: {got:?} vs VTK {want:?} ({} space)", p.color_space);
            }
        }
    }

    #[test]
    fn every_bundled_preset_parses_and_old_names_resolve() {
        assert!(names().len() >= 130, "{}", names().len());
        for n in names() {
            let p = lookup(n).unwrap();
            assert_eq!(p.points[0].0, 0.0, "{n}");
            assert!((p.points[p.points.len() - 1].0 - 1.0).abs() < 1e-9, "{n}");
            assert!(p.points.windows(2).all(|w| w[0].0 <= w[1].0), "{n}");
        }
        for (old, new) in [("Viridis (matplotlib)", "Viridis"), ("inferno (MATPLOTLIB)", "Inferno"), ("turbo", "Turbo")]
        {
            assert_eq!(lookup(old).unwrap().name, new);
        }
        assert!(lookup("no such map").is_none());
        assert!(lookup(DEFAULT_PRESET).is_some());
    }

    #[test]
    fn imports_paraview_json_and_picks_by_name() {
        let text = r#"[{"Name": "Test", "ColorSpace": "HSV", "RGBPoints": [-2, 0, 0, 1, 2, 1, 0, 0]},
                       {"Name": "Plain", "RGBPoints": [0, 0, 0, 0, 10, 1, 1, 1]},]"#;
        let p = parse_paraview(text, "t.json").unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].name, "Test");
        assert!(p[0].points.len() > 2 && p[0].points[0].0 == 0.0);
        assert_eq!(p[1].scaled_to([5.0, 7.0]), vec![(5.0, [0.0; 3]), (7.0, [1.0; 3])]);
        let e = parse_paraview(r#"[{"Name": "Bad", "RGBPoints": [0, 1, 2]}]"#, "b.json").unwrap_err().to_string();
        assert!(e.contains("b.json") && e.contains("Bad"), "{e}");

        let dir = std::env::temp_dir().join(format!("pbvr-presets-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("maps.json"), text).unwrap();
        for v in [serde_json::json!("maps.json:plain"), serde_json::json!({"file": "maps.json", "name": "Plain"})] {
            let c = resolve_colormap(&v, &dir, "colormap").unwrap();
            assert_eq!(c.points, vec![(0.0, [0.0; 3]), (1.0, [1.0; 3])], "{v}");
        }
        let first = resolve_colormap(&serde_json::json!("maps.json"), &dir, "colormap").unwrap();
        assert!(first.name.ends_with("Test"));
        let e = resolve_colormap(&serde_json::json!("maps.json:Nope"), &dir, "colormap").unwrap_err().to_string();
        assert!(e.contains("'colormap'") && e.contains("Nope"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
