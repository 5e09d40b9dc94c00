//! Named colour presets (ParaView's names), given on [0, 1] and scaled to a
//! transfer function's range.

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
        self.points.iter().map(|&(x, c)| (range[0] + x * (range[1] - range[0]), c)).collect()
    }
}

fn even(points: &[[f64; 3]]) -> Vec<(f64, [f64; 3])> {
    let n = (points.len() - 1).max(1) as f64;
    points.iter().enumerate().map(|(i, &c)| (i as f64 / n, c)).collect()
}

/// Every preset name.
pub fn names() -> Vec<&'static str> {
    all().into_iter().map(|p| p.name).collect()
}

/// Finds a preset by name (case-insensitive).
pub fn lookup(name: &str) -> Option<Preset> {
    all().into_iter().find(|p| p.name.eq_ignore_ascii_case(name))
}

fn all() -> Vec<Preset> {
    vec![
        Preset {
            name: "Cool to Warm",
            points: vec![
                (0.0, [0.231373, 0.298039, 0.752941]),
                (0.5, [0.865003, 0.865003, 0.865003]),
                (1.0, [0.705882, 0.0156863, 0.14902]),
            ],
        },
        Preset { name: "Grayscale", points: vec![(0.0, [0.0; 3]), (1.0, [1.0; 3])] },
        Preset { name: "Blue to Red Rainbow", points: vec![(0.0, [0.0, 0.0, 1.0]), (1.0, [1.0, 0.0, 0.0])] },
        Preset {
            name: "Jet",
            points: even(&[
                [0.0, 0.0, 0.5625],
                [0.0, 0.0, 1.0],
                [0.0, 1.0, 1.0],
                [0.5, 1.0, 0.5],
                [1.0, 1.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, 0.0, 0.0],
            ]),
        },
    ]
}
