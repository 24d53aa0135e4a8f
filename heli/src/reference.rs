//! Reference trajectories `x_d(t)` with their first and second derivatives.
//!
//! The paper does not state its references; docs/decisions.md (References) fixes a 1-s minimum-jerk move as the
//! default. Steps and sines are the options a user studying the controllers needs.

use crate::Vec2;
use serde::{Deserialize, Serialize};

/// A reference sample: position, velocity, acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RefSample {
    pub x: Vec2,
    pub dx: Vec2,
    pub ddx: Vec2,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RefKind {
    /// `p(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5` from 0 to `target` over `duration`.
    MinimumJerk,
    /// Jump from 0 to `target` at `start` (derivatives zero).
    Step,
    /// `amp sin(omega (t - start))` for `t >= start`.
    Sine,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    pub kind: RefKind,
    pub target: Vec2,
    pub start: f64,
    pub duration: f64,
    pub sine_amp: Vec2,
    pub sine_omega: f64,
}

impl Reference {
    /// The project's default (docs/decisions.md, References): 1-s minimum-jerk moves from 0 to 0.3 rad pitch
    /// and 0.5 rad yaw starting at t = 0 (sine settings at the controller FMU's start values).
    pub fn paper_default() -> Self {
        Self {
            kind: RefKind::MinimumJerk,
            target: Vec2::new(0.3, 0.5),
            start: 0.0,
            duration: 1.0,
            sine_amp: Vec2::new(0.2, 0.2),
            sine_omega: 1.0,
        }
    }

    pub fn at(&self, t: f64) -> RefSample {
        let tau = t - self.start;
        if tau < 0.0 {
            return RefSample::default();
        }
        match self.kind {
            RefKind::MinimumJerk => {
                if tau >= self.duration || self.duration <= 0.0 {
                    return RefSample {
                        x: self.target,
                        ..RefSample::default()
                    };
                }
                let r = tau / self.duration;
                let (r2, r3) = (r * r, r * r * r);
                let p = r3 * (10.0 - 15.0 * r + 6.0 * r2);
                let dp = 30.0 * r2 * (1.0 - 2.0 * r + r2) / self.duration;
                let ddp = 60.0 * r * (1.0 - 3.0 * r + 2.0 * r2) / (self.duration * self.duration);
                RefSample {
                    x: self.target * p,
                    dx: self.target * dp,
                    ddx: self.target * ddp,
                }
            }
            RefKind::Step => RefSample {
                x: self.target,
                ..RefSample::default()
            },
            RefKind::Sine => {
                let (s, c) = (self.sine_omega * tau).sin_cos();
                let w = self.sine_omega;
                RefSample {
                    x: self.sine_amp * s,
                    dx: self.sine_amp * (w * c),
                    ddx: self.sine_amp * (-w * w * s),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mj() -> Reference {
        Reference {
            kind: RefKind::MinimumJerk,
            target: Vec2::new(0.3, 0.5),
            start: 0.0,
            duration: 1.0,
            sine_amp: Vec2::zeros(),
            sine_omega: 0.0,
        }
    }

    #[test]
    fn minimum_jerk_endpoints_and_midpoint() {
        let r = mj();
        assert_eq!(r.at(-1.0), RefSample::default());
        assert_eq!(r.at(0.0).x, Vec2::zeros());
        assert_eq!(r.at(1.0).x, Vec2::new(0.3, 0.5));
        let mid = r.at(0.5);
        assert!((mid.x - Vec2::new(0.15, 0.25)).norm() < 1e-15);
        // Peak velocity of a minimum-jerk move is 15/8 of the mean velocity.
        assert!((mid.dx[0] - 0.3 * 1.875).abs() < 1e-12);
        assert!(mid.ddx.norm() < 1e-12);
    }

    #[test]
    fn minimum_jerk_derivatives_match_finite_differences() {
        let r = mj();
        let h = 1e-6;
        for t in [0.1, 0.33, 0.77, 0.95] {
            let fd = (r.at(t + h).x - r.at(t - h).x) / (2.0 * h);
            let fdd = (r.at(t + h).dx - r.at(t - h).dx) / (2.0 * h);
            assert!((fd - r.at(t).dx).norm() < 1e-7);
            assert!((fdd - r.at(t).ddx).norm() < 1e-6);
        }
    }

    #[test]
    fn minimum_jerk_enters_5_percent_band_near_0_8_s() {
        let r = mj();
        let t5 = (0..=1000)
            .map(|k| k as f64 * 1e-3)
            .find(|&t| r.at(t).x[0] >= 0.95 * 0.3)
            .unwrap_or(f64::NAN);
        assert!((t5 - 0.80).abs() < 0.03, "t5 = {t5}");
    }

    #[test]
    fn sine_derivatives() {
        let r = Reference {
            kind: RefKind::Sine,
            sine_amp: Vec2::new(0.2, 0.1),
            sine_omega: 2.0,
            ..mj()
        };
        let s = r.at(0.4);
        assert!((s.x[0] - 0.2 * (0.8f64).sin()).abs() < 1e-15);
        assert!((s.ddx[1] + 4.0 * 0.1 * (0.8f64).sin()).abs() < 1e-15);
    }
}
