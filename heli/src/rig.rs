//! What a real 2-DOF helicopter rig adds to eq. (1): amplifiers with per-axis limits, motors that
//! lag and do not turn below a dead band, quadrature encoders, a velocity that is estimated from
//! the encoder angle, measurement noise, and a pitch range that ends at a mechanical stop.
//!
//! Every effect has an "off" setting (the default) under which the code paths that use it are
//! skipped entirely, so the paper's ideal model is computed with the same arithmetic as before.

use crate::integrator::PlantState;
use crate::Vec2;
use serde::{Deserialize, Serialize};

/// The shortest motor lag time constant [s] accepted (other than 0, no lag).
pub const MIN_TAU: f64 = 1e-6;

/// Amplifier, motor and propeller of both axes: `u -> clamp -> first-order lag -> dead band`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Actuator {
    /// Amplifier output limits `[pitch, yaw]` [V].
    pub v_max: Vec2,
    /// Motor/propeller time constants [s]; 0: the thrust follows the voltage at once.
    pub tau: Vec2,
    /// Half-width of the dead band [V]: below it the rotor gives no torque, above it the torque
    /// grows from zero (`v - sign(v) dead_band`), so the map is continuous.
    pub dead_band: Vec2,
}

impl Actuator {
    /// The paper's actuator: a symmetric 24-V clamp and nothing else.
    pub const IDEAL: Self = Self {
        v_max: Vec2::new(24.0, 24.0),
        tau: Vec2::new(0.0, 0.0),
        dead_band: Vec2::new(0.0, 0.0),
    };

    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [("Vp_max", self.v_max.x), ("Vy_max", self.v_max.y)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v} V must be finite and >= 0"));
            }
        }
        for (name, v) in [("tau_p", self.tau.x), ("tau_y", self.tau.y)] {
            // Below a microsecond a lag is no lag, and its rate (u - w) / tau could overflow.
            if !(v == 0.0 || (MIN_TAU..=10.0).contains(&v)) {
                return Err(format!(
                    "{name} = {v} s must be 0 (no lag) or in [{MIN_TAU}, 10]"
                ));
            }
        }
        for (name, v) in [
            ("dead_band_p", self.dead_band.x),
            ("dead_band_y", self.dead_band.y),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v} V must be finite and >= 0 (0: none)"));
            }
        }
        Ok(())
    }

    /// The amplifier's output alone (what a step needs, inlined there).
    #[inline]
    pub fn clamped(&self, u: &Vec2) -> Vec2 {
        Vec2::new(
            u.x.clamp(-self.v_max.x, self.v_max.x),
            u.y.clamp(-self.v_max.y, self.v_max.y),
        )
    }

    /// The amplifier: each axis clamped to its own limit; whether any was clamped.
    pub fn amplifier(&self, u: &Vec2) -> (Vec2, bool) {
        let c = Vec2::new(
            u.x.clamp(-self.v_max.x, self.v_max.x),
            u.y.clamp(-self.v_max.y, self.v_max.y),
        );
        (c, c != *u)
    }

    /// Whether the thrust is anything but the clamped voltage itself.
    pub fn has_dynamics(&self) -> bool {
        // Four comparisons, not nalgebra's element iterators: this runs every step.
        self.tau.x != 0.0 || self.tau.y != 0.0 || self.dead_band.x != 0.0 || self.dead_band.y != 0.0
    }

    /// The lag state `dt` after it was `w0`, with the amplifier output `u` held: the exact
    /// solution of `tau w' = u - w` (an axis without lag follows `u`).
    pub fn lagged(&self, w0: &Vec2, u: &Vec2, dt: f64) -> Vec2 {
        let one = |w0: f64, u: f64, tau: f64| {
            if tau > 0.0 {
                u + (w0 - u) * (-dt / tau).exp()
            } else {
                u
            }
        };
        Vec2::new(one(w0.x, u.x, self.tau.x), one(w0.y, u.y, self.tau.y))
    }

    /// The factors `exp(-dt / tau)` per axis (0 without lag: the state follows `u` at once).
    pub fn decay(&self, dt: f64) -> Vec2 {
        let one = |tau: f64| if tau > 0.0 { (-dt / tau).exp() } else { 0.0 };
        Vec2::new(one(self.tau.x), one(self.tau.y))
    }

    /// [`Actuator::lagged`] with the factors of [`Actuator::decay`] computed once.
    pub fn lagged_by(w0: &Vec2, u: &Vec2, decay: &Vec2) -> Vec2 {
        u + (w0 - u).component_mul(decay)
    }

    /// `d w / dt` (0 on an axis without lag, whose state is unused).
    pub fn lag_rate(&self, w: &Vec2, u: &Vec2) -> Vec2 {
        let one = |w: f64, u: f64, tau: f64| if tau > 0.0 { (u - w) / tau } else { 0.0 };
        Vec2::new(one(w.x, u.x, self.tau.x), one(w.y, u.y, self.tau.y))
    }

    /// The voltage that makes torque in eq. (1), from the lag state `w` (or the clamped voltage
    /// on an axis without lag).
    pub fn effective(&self, w: &Vec2) -> Vec2 {
        let one = |v: f64, b: f64| {
            if b > 0.0 {
                if v.abs() <= b {
                    0.0
                } else {
                    v - b.copysign(v)
                }
            } else {
                v
            }
        };
        Vec2::new(one(w.x, self.dead_band.x), one(w.y, self.dead_band.y))
    }

    /// The torque-making voltage from the lag state `w` and the amplifier output `u`: an axis
    /// with a lag uses its state, one without uses `u`; both then pass the dead band.
    pub fn thrust(&self, w: &Vec2, u: &Vec2) -> Vec2 {
        let pick = |tau: f64, w: f64, u: f64| if tau > 0.0 { w } else { u };
        self.effective(&Vec2::new(
            pick(self.tau.x, w.x, u.x),
            pick(self.tau.y, w.y, u.y),
        ))
    }

    /// `d effective / d w` per axis: 0 inside the dead band, 1 outside.
    pub fn effective_slope(&self, w: &Vec2) -> Vec2 {
        let one = |v: f64, b: f64| if b > 0.0 && v.abs() <= b { 0.0 } else { 1.0 };
        Vec2::new(one(w.x, self.dead_band.x), one(w.y, self.dead_band.y))
    }
}

/// The end of the pitch range: an impact with a coefficient of restitution (0: the beam stops
/// dead and rests on the stop; 1: a lossless bounce).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PitchStop {
    pub enabled: bool,
    pub min: f64,
    pub max: f64,
    pub restitution: f64,
}

impl PitchStop {
    pub const OFF: Self = Self {
        enabled: false,
        min: -1.0,
        max: 1.0,
        restitution: 0.0,
    };

    pub fn validate(&self) -> Result<(), String> {
        if !self.enabled {
            return Ok(());
        }
        if !(self.min.is_finite() && self.max.is_finite() && self.min < self.max) {
            return Err(format!(
                "theta_min = {} rad and theta_max = {} rad must be finite with theta_min < theta_max",
                self.min, self.max
            ));
        }
        if !(0.0..=1.0).contains(&self.restitution) {
            return Err(format!(
                "restitution = {} must be in [0, 1]",
                self.restitution
            ));
        }
        Ok(())
    }

    /// Applied after each integrator substep: a beam past a stop is put back on it, and a
    /// velocity into the stop is reversed and scaled by the restitution. Returns whether it hit.
    /// The crossing is located to within one substep (h_max); that is the model's resolution.
    pub fn apply(&self, s: &mut PlantState) -> bool {
        if !self.enabled {
            return false;
        }
        let (x, v) = (s.x.x, s.dx.x);
        if x < self.min {
            s.x.x = self.min;
            if v < 0.0 {
                s.dx.x = -self.restitution * v;
            }
            true
        } else if x > self.max {
            s.x.x = self.max;
            if v > 0.0 {
                s.dx.x = -self.restitution * v;
            }
            true
        } else {
            false
        }
    }

    /// Whether a state lies within the range (initial states must).
    pub fn contains(&self, theta: f64) -> bool {
        !self.enabled || (self.min..=self.max).contains(&theta)
    }
}

/// Quadrature encoders on both axes. A counter counts edges from where it was zeroed (the
/// initial angle): the reading is the last edge passed, `origin + q floor((x - origin) / q)`,
/// so the error lies in `[0, q)` below the true angle when it moved up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Encoder {
    /// Counts per revolution `[pitch, yaw]`; 0: the angle is read exactly.
    pub counts: [i32; 2],
    pub origin: Vec2,
}

impl Encoder {
    pub const EXACT: Self = Self {
        counts: [0, 0],
        origin: Vec2::new(0.0, 0.0),
    };

    pub fn validate(&self) -> Result<(), String> {
        for (name, c) in [
            ("counts_theta", self.counts[0]),
            ("counts_psi", self.counts[1]),
        ] {
            if c < 0 {
                return Err(format!(
                    "{name} = {c} must be >= 0 counts per revolution (0: exact angle)"
                ));
            }
        }
        Ok(())
    }

    /// One count [rad] per axis (0 where exact).
    pub fn resolution(&self) -> Vec2 {
        let q = |c: i32| {
            if c > 0 {
                std::f64::consts::TAU / f64::from(c)
            } else {
                0.0
            }
        };
        Vec2::new(q(self.counts[0]), q(self.counts[1]))
    }

    /// Whether both angles are read exactly (no counts).
    pub fn is_exact(&self) -> bool {
        self.counts[0] <= 0 && self.counts[1] <= 0
    }

    pub fn read(&self, x: &Vec2) -> Vec2 {
        let q = self.resolution();
        let one = |x: f64, o: f64, q: f64| {
            if q > 0.0 {
                o + q * ((x - o) / q).floor()
            } else {
                x
            }
        };
        Vec2::new(one(x.x, self.origin.x, q.x), one(x.y, self.origin.y, q.y))
    }
}

/// xoshiro256++ (Blackman and Vigna), seeded through SplitMix64 as its authors recommend: a
/// small, fast, well-tested generator whose whole state is four words, so that it travels in
/// the FMU state and a restored run continues with the same numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    pub fn seeded(seed: u64) -> Self {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            x ^ (x >> 31)
        };
        Self {
            s: [next(), next(), next(), next()],
        }
    }

    /// The raw state, for tests against the reference implementation.
    pub fn from_state(s: [u64; 4]) -> Self {
        Self { s }
    }

    pub fn next_u64(&mut self) -> u64 {
        let [s0, s1, s2, s3] = self.s;
        let result = s0.wrapping_add(s3).rotate_left(23).wrapping_add(s0);
        let t = s1 << 17;
        let s2 = s2 ^ s0;
        let s3 = s3 ^ s1;
        let s1 = s1 ^ s2;
        let s0 = s0 ^ s3;
        self.s = [s0, s1, s2 ^ t, s3.rotate_left(45)];
        result
    }

    /// Uniform on [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Two independent standard normal numbers (Box-Muller).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        (r * c, r * s)
    }
}

/// Additive white measurement noise on `[theta, psi, dtheta, dpsi]`, one sample per
/// communication step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    pub std: [f64; 4],
    pub rng: Rng,
    /// The sample applied at the current communication point.
    pub current: [f64; 4],
}

impl Noise {
    pub fn new(std: [f64; 4], seed: u64) -> Self {
        Self {
            std,
            rng: Rng::seeded(seed),
            current: [0.0; 4],
        }
    }

    pub fn validate(std: &[f64; 4]) -> Result<(), String> {
        let names = ["noise_theta", "noise_psi", "noise_dtheta", "noise_dpsi"];
        for (name, s) in names.iter().zip(std.iter()) {
            if !(s.is_finite() && *s >= 0.0) {
                return Err(format!(
                    "{name} = {s} must be a finite standard deviation >= 0"
                ));
            }
        }
        Ok(())
    }

    pub fn is_off(&self) -> bool {
        let [a, b, c, d] = self.std;
        a == 0.0 && b == 0.0 && c == 0.0 && d == 0.0
    }

    /// Draw the sample for the next communication point. All four channels are always drawn, so
    /// that switching one channel on does not change the numbers the others get.
    pub fn draw(&mut self) {
        let (a, b) = self.rng.normal_pair();
        let (c, d) = self.rng.normal_pair();
        for ((o, s), n) in self
            .current
            .iter_mut()
            .zip(self.std.iter())
            .zip([a, b, c, d])
        {
            *o = s * n;
        }
    }
}

/// How the controller obtains the angular velocities it needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum VelocitySource {
    /// The velocity inputs (an ideal or separately measured rate, as in the paper).
    Inputs,
    /// A second-order low-pass filtered derivative of the angle inputs, `wn^2 s / (s^2 + 2 zeta
    /// wn s + wn^2)`, discretized with the bilinear transform at the controller's sample period:
    /// what laboratory rig software does with encoder angles.
    Filtered,
    /// The backward difference of consecutive angle samples.
    BackwardDifference,
}

/// The velocity estimator of both axes at one sample period `dt`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VelocityEstimator {
    pub source: VelocitySource,
    /// Cut-off frequency [Hz] and damping of the filter.
    pub cutoff_hz: f64,
    pub damping: f64,
    /// Transposed direct form II states per axis, and the previous angle sample.
    z1: Vec2,
    z2: Vec2,
    prev: Vec2,
    started: bool,
}

impl VelocityEstimator {
    pub fn new(source: VelocitySource, cutoff_hz: f64, damping: f64) -> Self {
        Self {
            source,
            cutoff_hz,
            damping,
            z1: Vec2::zeros(),
            z2: Vec2::zeros(),
            prev: Vec2::zeros(),
            started: false,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.source == VelocitySource::Filtered {
            if !(self.cutoff_hz.is_finite() && self.cutoff_hz > 0.0) {
                return Err(format!(
                    "velocity_cutoff = {} Hz must be > 0",
                    self.cutoff_hz
                ));
            }
            if !(self.damping.is_finite() && self.damping > 0.0) {
                return Err(format!("velocity_damping = {} must be > 0", self.damping));
            }
        }
        Ok(())
    }

    /// Bilinear-transform coefficients `(b0, b2, a1, a2)` (b1 = 0, b2 = -b0) at period `dt`.
    fn coefficients(&self, dt: f64) -> (f64, f64, f64, f64) {
        let wn = std::f64::consts::TAU * self.cutoff_hz;
        let k = 2.0 / dt;
        let a0 = k * k + 2.0 * self.damping * wn * k + wn * wn;
        let b0 = wn * wn * k / a0;
        let a1 = (2.0 * wn * wn - 2.0 * k * k) / a0;
        let a2 = (k * k - 2.0 * self.damping * wn * k + wn * wn) / a0;
        (b0, -b0, a1, a2)
    }

    /// The estimate for the angle sample `x` taken `dt` after the previous one, and the
    /// estimator after it (the caller commits it once the sample is final). The first sample
    /// starts the estimator at rest on that angle: estimate 0.
    pub fn sample(&self, x: &Vec2, dt: f64) -> (Vec2, Self) {
        let mut next = *self;
        next.prev = *x;
        next.started = true;
        if !self.started {
            if self.source == VelocitySource::Filtered {
                // At rest on x: y = 0 with z1 = (b1 + b2) x and z2 = b2 x.
                next.z1 = -x;
                next.z2 = -x;
            }
            return (Vec2::zeros(), next);
        }
        match self.source {
            VelocitySource::Inputs => (Vec2::zeros(), next),
            VelocitySource::BackwardDifference => ((x - self.prev) / dt, next),
            VelocitySource::Filtered => {
                let (b0, b2, a1, a2) = self.coefficients(dt);
                // States are kept divided by b0 (z1 = -x at rest, independent of dt), so that
                // a sample period that changes between samples needs no rescaling.
                let y = b0 * (x + self.z1);
                next.z1 = self.z2 - a1 * y / b0;
                next.z2 = (b2 * x - a2 * y) / b0;
                (y, next)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro256plusplus_matches_the_reference_sequence() {
        // The reference implementation's output for the state [1, 2, 3, 4] (as in rand_xoshiro's
        // tests).
        let mut r = Rng::from_state([1, 2, 3, 4]);
        let want: [u64; 10] = [
            41943041,
            58720359,
            3588806011781223,
            3591011842654386,
            9228616714210784205,
            9973669472204895162,
            14011001112246962877,
            12406186145184390807,
            15849039046786891736,
            10450023813501588000,
        ];
        for w in want {
            assert_eq!(r.next_u64(), w);
        }
    }

    #[test]
    fn normals_have_unit_variance_and_different_seeds_are_uncorrelated() {
        let n = 200_000;
        let mut a = Noise::new([1.0; 4], 1);
        let mut b = Noise::new([1.0; 4], 2);
        let (mut sum, mut sq, mut cross) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            a.draw();
            b.draw();
            sum += a.current[0];
            sq += a.current[0] * a.current[0];
            cross += a.current[0] * b.current[0];
        }
        let nf = n as f64;
        let mean = sum / nf;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((sq / nf - 1.0).abs() < 0.01, "variance {}", sq / nf);
        // 5 standard errors of a correlation estimate.
        assert!(
            (cross / nf).abs() < 5.0 / nf.sqrt(),
            "correlation {}",
            cross / nf
        );
    }

    #[test]
    fn lag_is_the_exact_exponential_and_dead_band_is_continuous() {
        let a = Actuator {
            v_max: Vec2::new(24.0, 15.0),
            tau: Vec2::new(0.02, 0.0),
            dead_band: Vec2::new(0.5, 0.5),
        };
        let w = a.lagged(&Vec2::zeros(), &Vec2::new(10.0, 10.0), 0.02);
        assert!((w.x - 10.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-12);
        assert_eq!(w.y, 10.0);
        assert_eq!(
            a.amplifier(&Vec2::new(30.0, -30.0)).0,
            Vec2::new(24.0, -15.0)
        );
        let e = a.effective(&Vec2::new(0.5, -0.6));
        assert_eq!(e.x, 0.0);
        assert!((e.y + 0.1).abs() < 1e-12);
        assert!(a.effective(&Vec2::new(0.5 + 1e-12, 0.0)).x.abs() < 1e-11);
    }

    #[test]
    fn encoder_reads_the_last_edge_passed() {
        let e = Encoder {
            counts: [4096, 0],
            origin: Vec2::zeros(),
        };
        let q = std::f64::consts::TAU / 4096.0;
        let r = e.read(&Vec2::new(2.5 * q, 0.123));
        assert!((r.x - 2.0 * q).abs() < 1e-15);
        assert_eq!(r.y, 0.123);
        assert!((e.read(&Vec2::new(-0.5 * q, 0.0)).x + q).abs() < 1e-15);
    }

    #[test]
    fn filtered_derivative_of_a_ramp_converges_to_its_slope() {
        let mut f = VelocityEstimator::new(VelocitySource::Filtered, 20.0, 0.85);
        let dt = 1e-3;
        let mut y = Vec2::zeros();
        for k in 0..2000 {
            let t = k as f64 * dt;
            let (out, next) = f.sample(&Vec2::new(0.7 * t + 0.1, -0.2 * t), dt);
            f = next;
            y = out;
        }
        assert!(
            (y.x - 0.7).abs() < 1e-9 && (y.y + 0.2).abs() < 1e-9,
            "{y:?}"
        );
        // A sine at the cut-off comes out attenuated by 1 / (2 zeta) and shifted.
        let mut f = VelocityEstimator::new(VelocitySource::Filtered, 20.0, 0.85);
        let w = std::f64::consts::TAU * 20.0;
        let mut peak: f64 = 0.0;
        for k in 0..4000 {
            let t = k as f64 * 1e-4;
            let (out, next) = f.sample(&Vec2::new((w * t).sin(), 0.0), 1e-4);
            f = next;
            if t > 0.2 {
                peak = peak.max(out.x.abs());
            }
        }
        let want = w / (2.0 * 0.85);
        assert!((peak / want - 1.0).abs() < 0.01, "peak {peak}, want {want}");
        let b = VelocityEstimator::new(VelocitySource::BackwardDifference, 20.0, 0.85);
        let (_, b) = b.sample(&Vec2::new(1.0, 2.0), 1e-3);
        let (v, _) = b.sample(&Vec2::new(1.001, 1.998), 1e-3);
        assert!((v.x - 1.0).abs() < 1e-9 && (v.y + 2.0).abs() < 1e-9);
    }

    #[test]
    fn pitch_stop_bounces_with_restitution() {
        let stop = PitchStop {
            enabled: true,
            min: -0.5,
            max: 0.5,
            restitution: 0.3,
        };
        let mut s = PlantState {
            x: Vec2::new(-0.51, 0.0),
            dx: Vec2::new(-2.0, 1.0),
        };
        assert!(stop.apply(&mut s));
        assert_eq!(s.x.x, -0.5);
        assert!((s.dx.x - 0.6).abs() < 1e-15);
        assert_eq!(s.dx.y, 1.0);
        assert!(!PitchStop::OFF.apply(&mut s));
    }
}
