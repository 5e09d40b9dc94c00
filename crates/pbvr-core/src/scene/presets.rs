//! Named colour presets with ParaView's names and control points, given on
//! [0, 1] and scaled to a transfer function's range, and import of ParaView
//! colormap preset JSON files. Presets ParaView interpolates in another colour
//! space (HSV, Diverging) are sampled here into enough RGB points that linear
//! RGB interpolation reproduces them.

use crate::error::{Error, Result};
use std::path::Path;

/// A colour map: `(x in 0..1, rgb)` points.
#[derive(Clone, Debug)]
pub struct Preset {
    /// ParaView's name.
    pub name: &'static str,
    /// Points on [0, 1].
    pub points: Vec<(f64, [f64; 3])>,
}

impl Preset {
    /// The points mapped onto `range`.
    pub fn scaled_to(&self, range: [f64; 2]) -> Vec<(f64, [f64; 3])> {
        scale_points(&self.points, range)
    }
}

fn scale_points(points: &[(f64, [f64; 3])], range: [f64; 2]) -> Vec<(f64, [f64; 3])> {
    points.iter().map(|&(x, c)| (range[0] + x * (range[1] - range[0]), c)).collect()
}

/// Every preset name.
pub fn names() -> Vec<&'static str> {
    all().into_iter().map(|p| p.name).collect()
}

/// Finds a preset by name (case-insensitive).
pub fn lookup(name: &str) -> Option<Preset> {
    all().into_iter().find(|p| p.name.eq_ignore_ascii_case(name))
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

fn all() -> Vec<Preset> {
    vec![
        Preset { name: "Cool to Warm", points: COOL_TO_WARM.to_vec() },
        Preset { name: "Viridis (matplotlib)", points: VIRIDIS.to_vec() },
        Preset { name: "Inferno (matplotlib)", points: INFERNO.to_vec() },
        // ParaView's "Jet" RGBPoints on [-1, 1] (-1, -0.777778, -0.269841, -0.015873, 0.238095,
        // 0.746032, 1), mapped to [0, 1].
        Preset {
            name: "Jet",
            points: vec![
                (0.0, [0.0, 0.0, 0.5625]),
                (0.111111, [0.0, 0.0, 1.0]),
                (0.365079, [0.0, 1.0, 1.0]),
                (0.492063, [0.5, 1.0, 0.5]),
                (0.619048, [1.0, 1.0, 0.0]),
                (0.873016, [1.0, 0.0, 0.0]),
                (1.0, [0.5, 0.0, 0.0]),
            ],
        },
        // ParaView: blue to red in HSV space (through cyan, green, yellow), sampled.
        Preset {
            name: "Blue to Red Rainbow",
            points: hsv_resample(&[(0.0, [0.0, 0.0, 1.0]), (1.0, [1.0, 0.0, 0.0])], 65),
        },
        Preset { name: "Grayscale", points: vec![(0.0, [0.0; 3]), (1.0, [1.0; 3])] },
    ]
}

/// A colour map read from a ParaView preset file.
#[derive(Clone, Debug)]
pub struct Imported {
    /// Its `Name`.
    pub name: String,
    /// Points normalised to [0, 1].
    pub points: Vec<(f64, [f64; 3])>,
}

impl Imported {
    /// The points mapped onto `range`.
    pub fn scaled_to(&self, range: [f64; 2]) -> Vec<(f64, [f64; 3])> {
        scale_points(&self.points, range)
    }
}

/// Parses a ParaView colormap preset JSON text (`[{"Name": .., "RGBPoints": [x, r, g, b, ..],
/// "ColorSpace": ..}, ..]`, or one such object). Points are normalised to [0, 1]; "HSV" presets
/// are resampled into RGB; other colour spaces (Lab, Diverging) are interpolated in RGB between
/// their points (exact for the dense matplotlib tables, approximate for sparse diverging maps).
pub fn parse_paraview(text: &str, file: &str) -> Result<Vec<Imported>> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| Error::parse(file, "(json)", format!("not valid JSON: {e}")))?;
    let list = match v {
        serde_json::Value::Array(a) => a,
        o @ serde_json::Value::Object(_) => vec![o],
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
        let space = p.get("ColorSpace").and_then(|c| c.as_str()).unwrap_or("RGB");
        if space.eq_ignore_ascii_case("HSV") && points.len() > 1 {
            points = hsv_resample(&points, 16 * points.len() + 1);
        }
        out.push(Imported { name, points });
    }
    if out.is_empty() {
        return Err(Error::parse(file, "(json)", "no preset with RGBPoints"));
    }
    Ok(out)
}

/// Reads a ParaView colormap preset file (see [`parse_paraview`]).
pub fn load_paraview(path: &Path) -> Result<Vec<Imported>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io { path: path.to_path_buf(), source: e })?;
    parse_paraview(&text, &path.display().to_string())
}

/// ParaView "Cool to Warm" (Moreland 2009; points 0: 0.231373 0.298039 0.752941, 0.5: 0.865003 grey,
/// 1: 0.705882 0.0156863 0.14902, ColorSpace Diverging) sampled at 33 points by Moreland's Msh
/// interpolation (sRGB, D65 Lab), as vtkColorTransferFunction does it.
const COOL_TO_WARM: [(f64, [f64; 3]); 33] = [
    (0.0, [0.231405, 0.298038, 0.752943]),
    (0.03125, [0.267716, 0.352442, 0.800760]),
    (0.0625, [0.305230, 0.405905, 0.844288]),
    (0.09375, [0.344039, 0.458148, 0.883092]),
    (0.125, [0.384117, 0.508828, 0.916792]),
    (0.15625, [0.425341, 0.557575, 0.945061]),
    (0.1875, [0.467504, 0.604007, 0.967632]),
    (0.21875, [0.510338, 0.647743, 0.984299]),
    (0.25, [0.553523, 0.688409, 0.994917]),
    (0.28125, [0.596701, 0.725646, 0.999405]),
    (0.3125, [0.639487, 0.759114, 0.997743]),
    (0.34375, [0.681478, 0.788495, 0.989974]),
    (0.375, [0.722258, 0.813500, 0.976198]),
    (0.40625, [0.761412, 0.833867, 0.956576]),
    (0.4375, [0.798524, 0.849366, 0.931320]),
    (0.46875, [0.833188, 0.859805, 0.900695]),
    (0.5, [0.865003, 0.865003, 0.865003]),
    (0.53125, [0.897538, 0.848612, 0.820621]),
    (0.5625, [0.923997, 0.827124, 0.774355]),
    (0.59375, [0.944439, 0.800730, 0.726667]),
    (0.625, [0.958910, 0.769633, 0.677997]),
    (0.65625, [0.967458, 0.734059, 0.628773]),
    (0.6875, [0.970145, 0.694249, 0.579401]),
    (0.71875, [0.967050, 0.650455, 0.530266]),
    (0.75, [0.958279, 0.602922, 0.481726]),
    (0.78125, [0.943964, 0.551869, 0.434116]),
    (0.8125, [0.924264, 0.497457, 0.387738]),
    (0.84375, [0.899371, 0.439730, 0.342869]),
    (0.875, [0.869508, 0.378497, 0.299759]),
    (0.90625, [0.834927, 0.313063, 0.258627]),
    (0.9375, [0.795915, 0.241471, 0.219675]),
    (0.96875, [0.752785, 0.157431, 0.183082]),
    (1.0, [0.705880, 0.015813, 0.149021]),
];

/// matplotlib `_viridis_data` (matplotlib 3.11, `_cm_listed.py`) at 64 of its 256 entries (x = index/255);
/// ParaView's "Viridis (matplotlib)" preset is the same table.
const VIRIDIS: [(f64, [f64; 3]); 64] = [
    (0.0, [0.267004, 0.004874, 0.329415]),
    (0.0156863, [0.272594, 0.025563, 0.353093]),
    (0.0313725, [0.277018, 0.050344, 0.375715]),
    (0.0470588, [0.280267, 0.073417, 0.397163]),
    (0.0627451, [0.282327, 0.094955, 0.417331]),
    (0.0784314, [0.283197, 0.115680, 0.436115]),
    (0.0941176, [0.282884, 0.135920, 0.453427]),
    (0.109804, [0.281412, 0.155834, 0.469201]),
    (0.12549, [0.278826, 0.175490, 0.483397]),
    (0.141176, [0.275191, 0.194905, 0.496005]),
    (0.156863, [0.270595, 0.214069, 0.507052]),
    (0.176471, [0.263663, 0.237631, 0.518762]),
    (0.192157, [0.257322, 0.256130, 0.526563]),
    (0.207843, [0.250425, 0.274290, 0.533103]),
    (0.223529, [0.243113, 0.292092, 0.538516]),
    (0.239216, [0.235526, 0.309527, 0.542944]),
    (0.254902, [0.227802, 0.326594, 0.546532]),
    (0.270588, [0.220057, 0.343307, 0.549413]),
    (0.286275, [0.212395, 0.359683, 0.551710]),
    (0.301961, [0.204903, 0.375746, 0.553533]),
    (0.317647, [0.197636, 0.391528, 0.554969]),
    (0.333333, [0.190631, 0.407061, 0.556089]),
    (0.34902, [0.183898, 0.422383, 0.556944]),
    (0.364706, [0.177423, 0.437527, 0.557565]),
    (0.380392, [0.171176, 0.452530, 0.557965]),
    (0.396078, [0.165117, 0.467423, 0.558141]),
    (0.411765, [0.159194, 0.482237, 0.558073]),
    (0.427451, [0.153364, 0.497000, 0.557724]),
    (0.443137, [0.147607, 0.511733, 0.557049]),
    (0.458824, [0.141935, 0.526453, 0.555991]),
    (0.47451, [0.136408, 0.541173, 0.554483]),
    (0.490196, [0.131172, 0.555899, 0.552459]),
    (0.509804, [0.125394, 0.574318, 0.549086]),
    (0.52549, [0.121831, 0.589055, 0.545623]),
    (0.541176, [0.119738, 0.603785, 0.541400]),
    (0.556863, [0.119699, 0.618490, 0.536347]),
    (0.572549, [0.122312, 0.633153, 0.530398]),
    (0.588235, [0.128087, 0.647749, 0.523491]),
    (0.603922, [0.137339, 0.662252, 0.515571]),
    (0.619608, [0.150148, 0.676631, 0.506589]),
    (0.635294, [0.166383, 0.690856, 0.496502]),
    (0.65098, [0.185783, 0.704891, 0.485273]),
    (0.666667, [0.208030, 0.718701, 0.472873]),
    (0.682353, [0.232815, 0.732247, 0.459277]),
    (0.698039, [0.259857, 0.745492, 0.444467]),
    (0.713725, [0.288921, 0.758394, 0.428426]),
    (0.729412, [0.319809, 0.770914, 0.411152]),
    (0.745098, [0.352360, 0.783011, 0.392636]),
    (0.760784, [0.386433, 0.794644, 0.372886]),
    (0.776471, [0.421908, 0.805774, 0.351910]),
    (0.792157, [0.458674, 0.816363, 0.329727]),
    (0.807843, [0.496615, 0.826376, 0.306377]),
    (0.823529, [0.535621, 0.835785, 0.281908]),
    (0.843137, [0.585678, 0.846661, 0.249897]),
    (0.858824, [0.626579, 0.854645, 0.223353]),
    (0.87451, [0.668054, 0.861999, 0.196293]),
    (0.890196, [0.709898, 0.868751, 0.169257]),
    (0.905882, [0.751884, 0.874951, 0.143228]),
    (0.921569, [0.793760, 0.880678, 0.120005]),
    (0.937255, [0.835270, 0.886029, 0.102646]),
    (0.952941, [0.876168, 0.891125, 0.095250]),
    (0.968627, [0.916242, 0.896091, 0.100717]),
    (0.984314, [0.955300, 0.901065, 0.118128]),
    (1.0, [0.993248, 0.906157, 0.143936]),
];

/// matplotlib `_inferno_data` (matplotlib 3.11, `_cm_listed.py`) at 64 of its 256 entries (x = index/255);
/// ParaView's "Inferno (matplotlib)" preset is the same table.
const INFERNO: [(f64, [f64; 3]); 64] = [
    (0.0, [0.001462, 0.000466, 0.013866]),
    (0.0156863, [0.006006, 0.004692, 0.038558]),
    (0.0313725, [0.013995, 0.011225, 0.071862]),
    (0.0470588, [0.025793, 0.019331, 0.105930]),
    (0.0627451, [0.042253, 0.028139, 0.141141]),
    (0.0784314, [0.061340, 0.036590, 0.177642]),
    (0.0941176, [0.081962, 0.043328, 0.215289]),
    (0.109804, [0.104551, 0.047008, 0.253430]),
    (0.12549, [0.129285, 0.047293, 0.290788]),
    (0.141176, [0.155850, 0.044559, 0.325338]),
    (0.156863, [0.183429, 0.040329, 0.354971]),
    (0.176471, [0.217949, 0.036615, 0.383522]),
    (0.192157, [0.244967, 0.037055, 0.400007]),
    (0.207843, [0.271347, 0.040922, 0.411976]),
    (0.223529, [0.297178, 0.047470, 0.420491]),
    (0.239216, [0.322610, 0.055634, 0.426377]),
    (0.254902, [0.347771, 0.064616, 0.430217]),
    (0.270588, [0.372768, 0.073915, 0.432400]),
    (0.286275, [0.397674, 0.083257, 0.433183]),
    (0.301961, [0.422549, 0.092501, 0.432714]),
    (0.317647, [0.447428, 0.101597, 0.431080]),
    (0.333333, [0.472328, 0.110547, 0.428334]),
    (0.34902, [0.497257, 0.119379, 0.424488]),
    (0.364706, [0.522206, 0.128150, 0.419549]),
    (0.380392, [0.547157, 0.136929, 0.413511]),
    (0.396078, [0.572081, 0.145797, 0.406369]),
    (0.411765, [0.596940, 0.154848, 0.398125]),
    (0.427451, [0.621685, 0.164184, 0.388781]),
    (0.443137, [0.646260, 0.173914, 0.378359]),
    (0.458824, [0.670599, 0.184153, 0.366879]),
    (0.47451, [0.694627, 0.195021, 0.354388]),
    (0.490196, [0.718264, 0.206636, 0.340931]),
    (0.509804, [0.747127, 0.222378, 0.322856]),
    (0.52549, [0.769556, 0.236077, 0.307485]),
    (0.541176, [0.791293, 0.250856, 0.291390]),
    (0.556863, [0.812239, 0.266786, 0.274661]),
    (0.572549, [0.832299, 0.283913, 0.257383]),
    (0.588235, [0.851384, 0.302260, 0.239636]),
    (0.603922, [0.869409, 0.321827, 0.221482]),
    (0.619608, [0.886302, 0.342586, 0.202968]),
    (0.635294, [0.902003, 0.364492, 0.184116]),
    (0.65098, [0.916462, 0.387481, 0.164924]),
    (0.666667, [0.929644, 0.411479, 0.145367]),
    (0.682353, [0.941521, 0.436405, 0.125409]),
    (0.698039, [0.952075, 0.462178, 0.105031]),
    (0.713725, [0.961293, 0.488716, 0.084289]),
    (0.729412, [0.969163, 0.515946, 0.063488]),
    (0.745098, [0.975677, 0.543798, 0.043618]),
    (0.760784, [0.980824, 0.572209, 0.028508]),
    (0.776471, [0.984591, 0.601122, 0.023606]),
    (0.792157, [0.986964, 0.630485, 0.030908]),
    (0.807843, [0.987926, 0.660250, 0.051750]),
    (0.823529, [0.987464, 0.690366, 0.079990]),
    (0.843137, [0.984865, 0.728427, 0.120785]),
    (0.858824, [0.981173, 0.759135, 0.156863]),
    (0.87451, [0.976108, 0.789974, 0.196018]),
    (0.890196, [0.969783, 0.820825, 0.238686]),
    (0.905882, [0.962517, 0.851476, 0.285546]),
    (0.921569, [0.954997, 0.881569, 0.337475]),
    (0.937255, [0.948683, 0.910473, 0.395289]),
    (0.952941, [0.946403, 0.937159, 0.458592]),
    (0.968627, [0.951740, 0.960587, 0.524203]),
    (0.984314, [0.966249, 0.980678, 0.587206]),
    (1.0, [0.988362, 0.998364, 0.644924]),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_have_paraview_names_and_sane_points() {
        for n in
            ["Cool to Warm", "Viridis (matplotlib)", "Inferno (matplotlib)", "Jet", "Blue to Red Rainbow", "Grayscale"]
        {
            let p = lookup(n).unwrap_or_else(|| panic!("{n}"));
            assert_eq!(p.points[0].0, 0.0);
            assert!((p.points[p.points.len() - 1].0 - 1.0).abs() < 1e-9);
            assert!(p.points.windows(2).all(|w| w[0].0 < w[1].0));
        }
        // The rainbow passes through green in the middle (HSV, not RGB, interpolation).
        let r = lookup("Blue to Red Rainbow").unwrap();
        let mid = r.points[32].1;
        assert!(mid[1] > 0.99 && mid[0] < 0.01 && mid[2] < 0.01, "{mid:?}");
        // Viridis starts dark purple and ends yellow.
        let v = lookup("viridis (matplotlib)").unwrap();
        assert!((v.points[0].1[0] - 0.267004).abs() < 1e-6 && v.points[63].1[1] > 0.9);
    }

    #[test]
    fn imports_paraview_json() {
        let text = r#"[{"Name": "Test", "ColorSpace": "HSV", "RGBPoints": [-2, 0, 0, 1, 2, 1, 0, 0]},
                       {"Name": "Plain", "RGBPoints": [0, 0, 0, 0, 10, 1, 1, 1]}]"#;
        let p = parse_paraview(text, "t.json").unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].name, "Test");
        assert!(p[0].points.len() > 2 && p[0].points[0].0 == 0.0);
        assert_eq!(p[1].scaled_to([5.0, 7.0]), vec![(5.0, [0.0; 3]), (7.0, [1.0; 3])]);
        let e = parse_paraview(r#"[{"Name": "Bad", "RGBPoints": [0, 1, 2]}]"#, "b.json").unwrap_err().to_string();
        assert!(e.contains("b.json") && e.contains("Bad"), "{e}");
    }
}
