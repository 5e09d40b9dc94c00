//! The frame-budget controller: chooses the work of the next frame so that the
//! measured frame time stays near a target while the camera moves.
//!
//! The cost model is linear in the two quantities a frame's work is made of:
//! `t ≈ a·candidates + b·subpixels + c` (candidates sampled, subpixels cleared
//! and resolved, and a fixed overhead), fitted online by recursive least
//! squares with forgetting from the measured frame times. Each frame the
//! controller solves the model for the work that meets the target and moves
//! the knobs part of the way there (a damped step, so noise does not make it
//! oscillate), inside a dead band of ±[`DEAD_BAND`] around the target where it
//! leaves the knobs alone (hysteresis).
//!
//! The knobs depend on the mode. Paper mode: p_max (continuous, between
//! [`Limits::min_particles`] and the scene's p_max) and, when p_max alone is
//! not enough, the subpixel level l (and, as a last resort at l = 1 and the
//! smallest p_max, the render resolution). Physical mode: the density is the
//! transfer function's, so the controller acts on the subpixel level and the
//! render resolution (a scale of the scene's image size).

use pbvr_core::Mode;

/// Relative half-width of the band around the target inside which the knobs stay put.
pub const DEAD_BAND: f64 = 0.05;
/// Fraction (in log space) of the way towards the model's answer taken per frame.
pub const GAIN: f64 = 0.6;
/// Forgetting factor of the least-squares fit (recent frames weigh more).
pub const FORGET: f64 = 0.9;

/// What the controller sets for a frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Knobs {
    /// p_max (paper mode), `None` in physical mode.
    pub particles: Option<u64>,
    /// Subpixel level l (l × l subpixels per pixel).
    pub level: u32,
    /// Render resolution as a fraction of the scene's image size (0..=1].
    pub scale: f64,
}

/// The range the knobs may take.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Smallest p_max.
    pub min_particles: u64,
    /// Largest p_max (the scene's: the controller never exceeds the scene's quality).
    pub max_particles: u64,
    /// Largest subpixel level (the scene's).
    pub max_level: u32,
    /// Smallest resolution scale.
    pub min_scale: f64,
}

/// One measured frame: what it did and how long it took.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// Measured frame time, ms.
    pub ms: f64,
    /// Candidates the frame sampled.
    pub candidates: f64,
    /// Subpixels of the frame (width · height · l²).
    pub subpixels: f64,
}

/// `t ≈ a·candidates + b·subpixels + c`, fitted by recursive least squares with forgetting.
/// Features are taken in millions so the fit is well scaled.
#[derive(Clone, Debug)]
pub struct CostModel {
    theta: [f64; 3],
    p: [[f64; 3]; 3],
}

impl Default for CostModel {
    fn default() -> Self {
        // A vague prior: 20 ms per million candidates, 2 ms per million subpixels, 1 ms overhead.
        let mut p = [[0.0; 3]; 3];
        for (i, row) in p.iter_mut().enumerate() {
            row[i] = 1e3;
        }
        CostModel { theta: [20.0, 2.0, 1.0], p }
    }
}

impl CostModel {
    fn x(candidates: f64, subpixels: f64) -> [f64; 3] {
        [candidates * 1e-6, subpixels * 1e-6, 1.0]
    }

    /// Predicted ms of a frame with this work.
    pub fn predict(&self, candidates: f64, subpixels: f64) -> f64 {
        let x = Self::x(candidates, subpixels);
        (0..3).map(|i| self.theta[i] * x[i]).sum()
    }

    /// The coefficients (a, b, c) in ms per million candidates, per million subpixels, and ms.
    pub fn coefficients(&self) -> [f64; 3] {
        self.theta
    }

    /// Adds one measurement to the fit.
    pub fn update(&mut self, m: &Measurement) {
        if !(m.ms.is_finite() && m.ms >= 0.0 && m.candidates.is_finite() && m.subpixels.is_finite()) {
            return;
        }
        let x = Self::x(m.candidates, m.subpixels);
        let px: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| self.p[i][j] * x[j]).sum());
        let denom = FORGET + (0..3).map(|i| x[i] * px[i]).sum::<f64>();
        if !(denom > 0.0) {
            return;
        }
        let k: [f64; 3] = std::array::from_fn(|i| px[i] / denom);
        let err = m.ms - self.predict(m.candidates, m.subpixels);
        for i in 0..3 {
            self.theta[i] += k[i] * err;
        }
        let mut p = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                p[i][j] = (self.p[i][j] - k[i] * px[j]) / FORGET;
            }
        }
        // Keep the covariance symmetric (rounding drifts it otherwise) and bounded (no wind-up
        // while the knobs rest).
        for i in 0..3 {
            for j in 0..i {
                let m = 0.5 * (p[i][j] + p[j][i]);
                p[i][j] = m;
                p[j][i] = m;
            }
            p[i][i] = p[i][i].clamp(1e-9, 1e6);
        }
        self.p = p;
    }
}

/// The model's answer `f` for the factor on the work, kept on the side of 1 the measurement
/// says (`naive` = target / measured) and between √naive and naive² of it: a poorly identified
/// model (the knobs barely moved, the view changed the work) may speed or slow the step, never
/// stall it or turn it round.
fn same_direction(f: f64, naive: f64) -> f64 {
    let (a, b) = (naive.sqrt(), naive * naive);
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    if f.is_finite() && f > 0.0 {
        f.clamp(lo, hi)
    } else if naive < 1.0 {
        // The fixed part alone exceeds the target: the biggest cut allowed.
        lo
    } else {
        hi
    }
}

/// The controller: a cost model, the knobs, and how to move them.
#[derive(Clone, Debug)]
pub struct Controller {
    /// Target frame time, ms.
    pub target_ms: f64,
    mode: Mode,
    limits: Limits,
    knobs: Knobs,
    /// Scene image size (the render size at scale 1).
    size: (u32, u32),
    model: CostModel,
    /// Candidates per unit of p_max (paper) or per subpixel (physical), from the last frames.
    ratio: Option<f64>,
}

impl Controller {
    /// A controller for `mode` starting from `start`, for a scene image of `size`.
    pub fn new(mode: Mode, start: Knobs, limits: Limits, target_ms: f64, size: (u32, u32)) -> Controller {
        let mut c =
            Controller { target_ms, mode, limits, knobs: start, size, model: CostModel::default(), ratio: None };
        c.knobs = c.clamp(start);
        c
    }

    /// Changes the scene image size (a resize): the knobs and the cost model are kept.
    pub fn set_size(&mut self, size: (u32, u32)) {
        self.size = (size.0.max(1), size.1.max(1));
    }

    /// The knobs for the next frame.
    pub fn knobs(&self) -> Knobs {
        self.knobs
    }

    /// The fitted cost model.
    pub fn model(&self) -> &CostModel {
        &self.model
    }

    /// Subpixels of a frame at level `level` and scale `scale`.
    pub fn subpixels(&self, level: u32, scale: f64) -> f64 {
        let (w, h) = self.scaled_size(scale);
        w as f64 * h as f64 * (level as f64).powi(2)
    }

    /// The render size at `scale` (at least 1 × 1).
    pub fn scaled_size(&self, scale: f64) -> (u32, u32) {
        let f = |n: u32| ((n as f64 * scale).round() as u32).clamp(1, n.max(1));
        (f(self.size.0), f(self.size.1))
    }

    fn clamp(&self, k: Knobs) -> Knobs {
        let l = &self.limits;
        Knobs {
            particles: k.particles.map(|p| p.clamp(l.min_particles, l.max_particles.max(l.min_particles))),
            level: k.level.clamp(1, l.max_level.max(1)),
            scale: if k.scale.is_finite() { k.scale.clamp(l.min_scale.min(1.0), 1.0) } else { 1.0 },
        }
    }

    /// Candidates the model expects of `k`.
    fn candidates_of(&self, k: &Knobs, ratio: f64) -> f64 {
        match (self.mode, k.particles) {
            (Mode::Paper, Some(p)) => ratio * p as f64,
            _ => ratio * self.subpixels(k.level, k.scale),
        }
    }

    /// Predicted ms of a frame with knobs `k` (after at least one measurement).
    pub fn predict(&self, k: &Knobs) -> Option<f64> {
        let r = self.ratio?;
        Some(self.model.predict(self.candidates_of(k, r), self.subpixels(k.level, k.scale)))
    }

    /// Takes the measurement of the frame drawn with [`Controller::knobs`] and returns the knobs
    /// of the next one.
    pub fn observe(&mut self, m: Measurement) -> Knobs {
        if !(m.ms.is_finite() && m.ms > 0.0) {
            return self.knobs;
        }
        self.model.update(&m);
        let unit = match (self.mode, self.knobs.particles) {
            (Mode::Paper, Some(p)) => p as f64,
            _ => m.subpixels,
        };
        if unit > 0.0 && m.candidates > 0.0 {
            let r = m.candidates / unit;
            self.ratio = Some(match self.ratio {
                Some(old) => 0.5 * old + 0.5 * r,
                None => r,
            });
        }
        let t = self.target_ms;
        if (m.ms - t).abs() <= DEAD_BAND * t {
            return self.knobs;
        }
        self.knobs = match self.mode {
            Mode::Paper if self.knobs.particles.is_some() => self.step_paper(&m),
            _ => self.step_physical(&m),
        };
        self.knobs
    }

    /// The factor by which this frame's work must grow to meet the target: the model's answer
    /// where it is sane, else the plain ratio target / measured.
    fn work_factor(&self, m: &Measurement, fixed_ms: f64) -> f64 {
        let t = self.target_ms;
        let naive = t / m.ms;
        let fixed = fixed_ms.clamp(0.0, 0.9 * m.ms);
        // Only the variable part of the frame scales with the knob.
        let f = (t - fixed) / (m.ms - fixed);
        same_direction(f, naive)
    }

    /// The damped factor on the resolution scale that meets the target, from the model's
    /// subpixel term (the subpixel count goes as the scale squared).
    fn scale_factor(&self, m: &Measurement) -> f64 {
        let [a, b, c] = self.model.coefficients();
        let naive = self.target_ms / m.ms;
        let variable = b * m.subpixels * 1e-6;
        let fixed = a.max(0.0) * m.candidates * 1e-6 + c.max(0.0);
        let f = if b > 0.0 && variable > 0.0 { (self.target_ms - fixed) / variable } else { naive };
        same_direction(f, naive).powf(GAIN).sqrt()
    }

    fn step_paper(&self, m: &Measurement) -> Knobs {
        let mut k = self.knobs;
        let p = k.particles.unwrap_or(self.limits.max_particles) as f64;
        let [_, b, c] = self.model.coefficients();
        // Time that does not scale with p_max at this level: subpixels and overhead.
        let fixed = (b.max(0.0) * m.subpixels * 1e-6 + c.max(0.0)).max(0.0);
        let f = self.work_factor(m, fixed);
        let want = p * f;
        let stepped = p * f.powf(GAIN);
        let l = self.limits;
        if k.scale < 1.0 && f > 1.0 {
            // Room again after the resolution was lowered: the resolution comes back first.
            k.scale *= self.scale_factor(m);
        } else if want < l.min_particles as f64 && k.level > 1 {
            // p_max alone cannot get down to the target: one subpixel level less.
            k.level -= 1;
        } else if want < l.min_particles as f64 {
            // Level 1 and the smallest p_max are still too slow: lower the render resolution.
            k.scale *= self.scale_factor(m);
        } else if want > l.max_particles as f64 && k.level < l.max_level {
            // Room to spare at the largest p_max: one level more if the model says the target
            // still leaves at least twice the smallest p_max there (hysteresis against
            // switching back).
            let up = Knobs { level: k.level + 1, ..k };
            let s_up = self.subpixels(up.level, up.scale);
            let [a, b, c] = self.model.coefficients();
            if let Some(r) = self.ratio {
                let budget = self.target_ms - b.max(0.0) * s_up * 1e-6 - c.max(0.0);
                let p_up = if a > 0.0 { budget / (a * 1e-6 * r) } else { 0.0 };
                if p_up >= 2.0 * l.min_particles as f64 {
                    k.level = up.level;
                    k.particles = Some(p_up.min(p).round() as u64);
                    return self.clamp(k);
                }
            }
            k.particles = Some(stepped.round() as u64);
        } else {
            k.particles = Some(stepped.round() as u64);
        }
        self.clamp(k)
    }

    fn step_physical(&self, m: &Measurement) -> Knobs {
        let mut k = self.knobs;
        let [_, _, c] = self.model.coefficients();
        let f = self.work_factor(m, c.max(0.0));
        // Work scales with the subpixel count; aim for that many subpixels.
        let s_now = self.subpixels(k.level, k.scale).max(1.0);
        let s_want = s_now * f.powf(GAIN);
        let (w, h) = self.size;
        let pixels = w as f64 * h as f64;
        // The largest level whose needed scale stays high (0.8 to move up, 0.6 to stay).
        let scale_at = |l: u32| (s_want / (pixels * (l as f64).powi(2))).sqrt();
        let mut level = k.level;
        while level < self.limits.max_level && scale_at(level + 1) >= 0.8 {
            level += 1;
        }
        while level > 1 && scale_at(level) < 0.6 {
            level -= 1;
        }
        k.level = level;
        k.scale = scale_at(level).min(1.0);
        self.clamp(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny deterministic random stream (xorshift) for the simulated noise.
    struct Noise(u64);
    impl Noise {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        /// Roughly normal, mean 0, sd 1 (sum of 4 uniforms).
        fn gauss(&mut self) -> f64 {
            ((0..4).map(|_| self.next()).sum::<f64>() - 2.0) * 3f64.sqrt()
        }
    }

    /// The simulated renderer: true coefficients, a view-dependent candidate ratio, and noise.
    struct Sim {
        a: f64,
        b: f64,
        c: f64,
        noise: Noise,
        sd: f64,
    }

    impl Sim {
        fn frame(&mut self, ctl: &Controller, mode: Mode, frame: usize) -> Measurement {
            let k = ctl.knobs();
            // The visible share of the mesh drifts as the camera orbits (±20 %).
            let view = 1.0 + 0.2 * (frame as f64 * 0.05).sin();
            let subpixels = ctl.subpixels(k.level, k.scale);
            let candidates = match mode {
                Mode::Paper => 0.4 * view * k.particles.unwrap() as f64,
                Mode::Physical => 0.05 * view * subpixels,
            };
            let clean = self.a * candidates * 1e-6 + self.b * subpixels * 1e-6 + self.c;
            let ms = (clean * (1.0 + self.sd * self.noise.gauss())).max(0.1);
            Measurement { ms, candidates, subpixels }
        }
    }

    fn run(mode: Mode, sim: &mut Sim, start: Knobs, target: f64, frames: usize) -> (Vec<f64>, Vec<Knobs>) {
        let limits = Limits { min_particles: 10_000, max_particles: 12_000_000, max_level: 5, min_scale: 0.25 };
        let mut ctl = Controller::new(mode, start, limits, target, (1200, 800));
        let (mut times, mut knobs) = (Vec::new(), Vec::new());
        for i in 0..frames {
            let m = sim.frame(&ctl, mode, i);
            times.push(m.ms);
            knobs.push(ctl.knobs());
            ctl.observe(m);
        }
        (times, knobs)
    }

    fn median(v: &[f64]) -> f64 {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    /// Settles: the second half's median within ±10 % of the target and ≥ 80 % of its frames
    /// within ±25 %.
    fn assert_settles(times: &[f64], target: f64) {
        let half = &times[times.len() / 2..];
        let med = median(half);
        assert!((med - target).abs() <= 0.1 * target, "median {med:.1} ms vs target {target} ms: {times:.1?}");
        let within = half.iter().filter(|t| (**t - target).abs() <= 0.25 * target).count();
        assert!(within * 5 >= half.len() * 4, "{within} of {} frames within ±25 %: {half:.1?}", half.len());
    }

    /// Counts reversals of the knob's direction in the second half (oscillation).
    fn reversals(values: &[f64]) -> usize {
        let d: Vec<f64> = values.windows(2).map(|w| w[1] - w[0]).filter(|d| *d != 0.0).collect();
        d.windows(2).filter(|w| w[0].signum() != w[1].signum()).count()
    }

    #[test]
    fn paper_mode_settles_on_p_max_with_noise() {
        let mut sim = Sim { a: 25.0, b: 1.5, c: 4.0, noise: Noise(7), sd: 0.05 };
        let start = Knobs { particles: Some(12_000_000), level: 5, scale: 1.0 };
        let (times, knobs) = run(Mode::Paper, &mut sim, start, 50.0, 240);
        assert_settles(&times, 50.0);
        // 12 M particles at l = 5 would take ~160 ms: p_max came down.
        assert!(knobs.last().unwrap().particles.unwrap() < 4_000_000, "{:?}", knobs.last());
    }

    #[test]
    fn paper_mode_lowers_the_level_when_p_max_is_not_enough() {
        // Subpixels dominate: even the smallest p_max is too slow at l = 5 and 4.
        let mut sim = Sim { a: 25.0, b: 8.0, c: 2.0, noise: Noise(3), sd: 0.03 };
        let start = Knobs { particles: Some(2_000_000), level: 5, scale: 1.0 };
        let (times, knobs) = run(Mode::Paper, &mut sim, start, 50.0, 200);
        assert_settles(&times, 50.0);
        assert!(knobs.last().unwrap().level <= 2, "{:?}", knobs.last());
    }

    #[test]
    fn paper_mode_raises_the_level_when_there_is_room() {
        // The scene's full quality (12 M, l = 5) would take ~62 ms: above the target.
        let mut sim = Sim { a: 10.0, b: 0.5, c: 2.0, noise: Noise(11), sd: 0.03 };
        let start = Knobs { particles: Some(100_000), level: 1, scale: 1.0 };
        let (times, knobs) = run(Mode::Paper, &mut sim, start, 50.0, 200);
        assert_settles(&times, 50.0);
        assert!(knobs.last().unwrap().level >= 3, "{:?}", knobs.last());
    }

    #[test]
    fn paper_mode_lowers_the_resolution_as_a_last_resort() {
        // A large fixed cost per pixel: level 1 and the smallest p_max are still too slow at
        // full resolution (b·S = 60 ms at l = 1).
        let mut sim = Sim { a: 25.0, b: 62.5, c: 2.0, noise: Noise(17), sd: 0.03 };
        let start = Knobs { particles: Some(1_000_000), level: 2, scale: 1.0 };
        let (times, knobs) = run(Mode::Paper, &mut sim, start, 50.0, 240);
        assert_settles(&times, 50.0);
        let last = knobs.last().unwrap();
        assert!(last.level == 1 && last.scale < 1.0, "{last:?}");
    }

    #[test]
    fn physical_mode_acts_on_level_and_resolution() {
        let mut sim = Sim { a: 40.0, b: 2.0, c: 3.0, noise: Noise(5), sd: 0.05 };
        let start = Knobs { particles: None, level: 5, scale: 1.0 };
        let (times, knobs) = run(Mode::Physical, &mut sim, start, 50.0, 240);
        assert_settles(&times, 50.0);
        let last = knobs.last().unwrap();
        assert!(last.level < 5 || last.scale < 1.0, "{last:?}");
    }

    #[test]
    fn no_oscillation_in_the_settled_state() {
        let mut sim = Sim { a: 25.0, b: 1.5, c: 4.0, noise: Noise(99), sd: 0.02 };
        let start = Knobs { particles: Some(12_000_000), level: 3, scale: 1.0 };
        let (times, knobs) = run(Mode::Paper, &mut sim, start, 50.0, 240);
        assert_settles(&times, 50.0);
        // With 2 % noise the dead band holds the knob still most of the time: few reversals.
        let p: Vec<f64> = knobs[120..].iter().map(|k| k.particles.unwrap() as f64).collect();
        let r = reversals(&p);
        assert!(r <= 12, "{r} reversals of p_max in 120 settled frames");
        // And the levels do not flip back and forth.
        let flips = knobs[120..].windows(2).filter(|w| w[0].level != w[1].level).count();
        assert!(flips <= 2, "{flips} level changes in the settled half");
    }

    #[test]
    fn settles_for_many_noise_streams_and_starts() {
        for seed in 1..=12u64 {
            for (b, level) in [(1.5, 5), (4.0, 3), (0.5, 1)] {
                let mut sim = Sim { a: 25.0, b, c: 4.0, noise: Noise(seed * 7919), sd: 0.06 };
                let start = Knobs { particles: Some(1_000_000), level, scale: 1.0 };
                let (times, _) = run(Mode::Paper, &mut sim, start, 50.0, 240);
                assert_settles(&times, 50.0);
            }
        }
    }

    #[test]
    fn the_model_learns_the_coefficients() {
        let mut m = CostModel::default();
        let mut noise = Noise(1);
        for i in 0..400 {
            let c = 1e6 * (1.0 + (i % 7) as f64);
            let s = 1e6 * (1.0 + (i % 5) as f64);
            let ms = 25.0 * c * 1e-6 + 3.0 * s * 1e-6 + 4.0 + 0.01 * noise.gauss();
            m.update(&Measurement { ms, candidates: c, subpixels: s });
        }
        let [a, b, c] = m.coefficients();
        assert!((a - 25.0).abs() < 0.1 && (b - 3.0).abs() < 0.1 && (c - 4.0).abs() < 0.3, "{a} {b} {c}");
    }

    #[test]
    fn bad_measurements_change_nothing() {
        let limits = Limits { min_particles: 10, max_particles: 100, max_level: 3, min_scale: 0.5 };
        let start = Knobs { particles: Some(50), level: 2, scale: 1.0 };
        let mut ctl = Controller::new(Mode::Paper, start, limits, 50.0, (10, 10));
        for ms in [f64::NAN, -1.0, 0.0, f64::INFINITY] {
            assert_eq!(ctl.observe(Measurement { ms, candidates: 1.0, subpixels: 1.0 }), start);
        }
    }
}
