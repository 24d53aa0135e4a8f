//! Conventional SMC, eq. (4), and the smooth robust adaptive SMC (SRASMC), eq. (11).

use crate::plant::{f0, g0, phi, saturate, w_matrix, PlantParams};
use crate::projection::Projection;
use crate::reference::RefSample;
use crate::{Mat2, Mat5x2, Vec2, Vec5};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Law {
    /// Eq. (11).
    Srasmc,
    /// Eq. (4) with the nominal model.
    Smc,
}

/// Form of the ĝ0 adaptation law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GLaw {
    /// `Gamma2 u s^T`, as printed in eq. (6)/(11).
    AsPrinted,
    /// `Gamma2 s u^T`, the form the Lyapunov step (8)-(9) needs to cancel `s^T g~0 u`.
    Transposed,
}

/// Controller gains of section 4 (diagonal matrices stored as their diagonals).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    pub c: Vec2,
    pub k: Vec2,
    pub gamma1: Vec5,
    pub gamma2: Vec2,
    pub eta: f64,
    pub epsilon: f64,
    pub sigma: f64,
    /// Output limits `[pitch, yaw]` [V]: the controller's model of the amplifiers.
    pub v_max: Vec2,
}

impl Gains {
    /// Section 4 with the project's decisions: Gamma1 = 1e3 I5, sigma = 0.02 (docs/decisions.md).
    pub const PAPER: Self = Self {
        c: Vec2::new(10.0, 10.0),
        k: Vec2::new(20.0, 20.0),
        gamma1: Vec5::new(1e3, 1e3, 1e3, 1e3, 1e3),
        gamma2: Vec2::new(2.5, 2.5),
        eta: 1.0,
        epsilon: 0.01,
        sigma: 0.02,
        v_max: Vec2::new(24.0, 24.0),
    };

    /// The paper's lower bound for sigma: `sqrt(2 eta mu eps / lambda_min(K))`, mu = W(1/e).
    pub fn sigma_lower_bound(&self) -> f64 {
        const MU: f64 = 0.278_464_542_761_073_8;
        (2.0 * self.eta * MU * self.epsilon / self.k.min()).sqrt()
    }

    pub fn validate(&self) -> Result<(), String> {
        let checks: [(&str, bool); 8] = [
            ("c_theta, c_psi", self.c.iter().all(|v| *v > 0.0)),
            ("K_theta, K_psi", self.k.iter().all(|v| *v > 0.0)),
            ("Gamma1_1..Gamma1_5", self.gamma1.iter().all(|v| *v >= 0.0)),
            ("Gamma2_1, Gamma2_2", self.gamma2.iter().all(|v| *v >= 0.0)),
            ("eta", self.eta >= 0.0),
            ("epsilon", self.epsilon > 0.0),
            ("sigma", self.sigma >= 0.0),
            ("Vp_max, Vy_max", self.v_max.iter().all(|v| *v > 0.0)),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((name, _)) => Err(format!(
                "controller gain {name} out of range (see the model description)"
            )),
            None => Ok(()),
        }
    }
}

/// Measured plant state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Measurement {
    pub x: Vec2,
    pub dx: Vec2,
}

/// `s = c e + de` (section 3.1).
pub fn sliding_surface(c: &Vec2, e: &Vec2, de: &Vec2) -> Vec2 {
    c.component_mul(e) + de
}

/// The adapted estimates of eq. (11).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimates {
    pub w: Mat5x2,
    pub g: Mat2,
}

impl Estimates {
    /// Initial estimates: the nominal W and g0 at theta = 0 (docs/decisions.md).
    pub fn nominal(p: &PlantParams) -> Self {
        Self {
            w: w_matrix(p, 0.0),
            g: g0(p, 0.0),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlError {
    /// The (estimated) control-gain matrix cannot be inverted.
    SingularGain,
    /// The computed voltage is not finite (e.g. measurements of absurd size).
    NonFinite,
}

/// What the controller sends at one communication point, with the signals users plot.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ControlOutput {
    /// Voltages after clamping to `V_max`: what the plant receives and the adaptation uses.
    pub u: Vec2,
    /// The voltages the law asked for, before clamping.
    pub u_raw: Vec2,
    pub saturated: bool,
    pub s: Vec2,
    pub e: Vec2,
    pub phi: Vec5,
}

fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Common tail of eqs. (4) and (11): `u = -G^-1 (F + c de - ddx_d + K s + eta sw(s))`.
fn control(
    g: &Mat2,
    f: &Vec2,
    gains: &Gains,
    de: &Vec2,
    s: &Vec2,
    ddxd: &Vec2,
    sw: Vec2,
) -> Result<Vec2, ControlError> {
    let v = f + gains.c.component_mul(de) - ddxd + gains.k.component_mul(s) + sw * gains.eta;
    let gi = g.try_inverse().ok_or(ControlError::SingularGain)?;
    let u = -(gi * v);
    if u.iter().all(|x| x.is_finite()) {
        Ok(u)
    } else {
        Err(ControlError::NonFinite)
    }
}

/// Eq. (4) with the nominal `f0`, `g0` evaluated at the measured state; output clamped.
pub fn smc_control(
    p_nom: &PlantParams,
    gains: &Gains,
    m: &Measurement,
    r: &RefSample,
) -> Result<ControlOutput, ControlError> {
    let e = m.x - r.x;
    let de = m.dx - r.dx;
    let s = sliding_surface(&gains.c, &e, &de);
    let raw = control(
        &g0(p_nom, m.x[0]),
        &f0(p_nom, &m.x, &m.dx),
        gains,
        &de,
        &s,
        &r.ddx,
        s.map(sign),
    )?;
    let (u, saturated) = saturate(&raw, &gains.v_max);
    Ok(ControlOutput {
        u,
        u_raw: raw,
        saturated,
        s,
        e,
        phi: phi(&m.x, &m.dx),
    })
}

/// Control part of eq. (11); output clamped.
pub fn srasmc_control(
    est: &Estimates,
    gains: &Gains,
    m: &Measurement,
    r: &RefSample,
) -> Result<ControlOutput, ControlError> {
    let e = m.x - r.x;
    let de = m.dx - r.dx;
    let s = sliding_surface(&gains.c, &e, &de);
    let ph = phi(&m.x, &m.dx);
    let sw = s.map(|si| (si / gains.epsilon).tanh());
    let raw = control(
        &est.g,
        &(est.w.transpose() * ph),
        gains,
        &de,
        &s,
        &r.ddx,
        sw,
    )?;
    let (u, saturated) = saturate(&raw, &gains.v_max);
    Ok(ControlOutput {
        u,
        u_raw: raw,
        saturated,
        s,
        e,
        phi: ph,
    })
}

/// Adaptation rates of eq. (11) (zero inside the dead zone `||s|| < sigma`).
pub fn adaptation_rates(
    gains: &Gains,
    g_law: GLaw,
    phi: &Vec5,
    s: &Vec2,
    u: &Vec2,
) -> (Mat5x2, Mat2) {
    if s.norm() < gains.sigma {
        return (Mat5x2::zeros(), Mat2::zeros());
    }
    let dw = (gains.gamma1.component_mul(phi)) * s.transpose();
    let dg = match g_law {
        GLaw::AsPrinted => gains.gamma2.component_mul(u) * s.transpose(),
        GLaw::Transposed => gains.gamma2.component_mul(s) * u.transpose(),
    };
    (dw, dg)
}

/// What one adaptation update did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Adaptation {
    Applied,
    /// `||s|| < sigma`.
    DeadZone,
    /// Output clamped and `freeze_when_saturated` set.
    FrozenSaturated,
    /// The update would have made ĝ0 (near-)singular, passed it through a singular matrix (the
    /// determinant changes sign), or made an estimate non-finite: it was refused and the
    /// estimates kept, so the output stays finite.
    Refused,
}

/// The controller's configuration (its parameters in the FMU).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    pub law: Law,
    pub g_law: GLaw,
    pub freeze_when_saturated: bool,
    /// Adapt on the augmented error `s - xi` (see [`ControllerConfig::xi_rate`]).
    pub augmented_error: bool,
    /// Parameter projection of the estimates (`crate::projection`); `None` is the paper's law.
    pub projection: Option<Projection>,
    pub gains: Gains,
    pub p_nom: PlantParams,
}

impl ControllerConfig {
    pub fn paper() -> Self {
        Self {
            law: Law::Srasmc,
            g_law: GLaw::AsPrinted,
            freeze_when_saturated: false,
            augmented_error: false,
            projection: None,
            gains: Gains::PAPER,
            p_nom: PlantParams::NOMINAL,
        }
    }

    /// An update is refused if it brings `|det ĝ0|` below this fraction of its initial value.
    pub const SINGULARITY_FRACTION: f64 = 1e-3;

    pub fn output(
        &self,
        est: &Estimates,
        m: &Measurement,
        r: &RefSample,
    ) -> Result<ControlOutput, ControlError> {
        match self.law {
            Law::Srasmc => srasmc_control(est, &self.gains, m, r),
            Law::Smc => smc_control(&self.p_nom, &self.gains, m, r),
        }
    }

    /// What the adaptation sees: the output with the sliding variable replaced by the
    /// augmented error `s - xi` when `augmented_error` is set, the output itself otherwise.
    pub fn adaptation_view(&self, out: &ControlOutput, xi: &Vec2) -> ControlOutput {
        if self.augmented_error {
            ControlOutput {
                s: out.s - xi,
                ..*out
            }
        } else {
            *out
        }
    }

    /// The rate of the auxiliary state of the augmented error, `xi' = -K xi + g_hat (u - u_raw)`:
    /// the part of the sliding variable that the clamping of the output causes. With the
    /// estimates exact, `s' = -K s - eta tanh(s / epsilon) + g_hat (u - u_raw)` under
    /// saturation, so `s - xi` is the error the estimates are answerable for (Karason and
    /// Annaswamy, IEEE TAC 39(11), 1994; Chen, Ge and Ren, Automatica 47(3), 2011). Zero when
    /// the option is off or the law is SMC.
    pub fn xi_rate(&self, est: &Estimates, out: &ControlOutput, xi: &Vec2) -> Vec2 {
        if !self.augmented_error || self.law != Law::Srasmc {
            return Vec2::zeros();
        }
        est.g * (out.u - out.u_raw) - self.gains.k.component_mul(xi)
    }

    /// `xi` after a step of length `h` with `g_hat`, `u` and `u_raw` held: the linear ODE's
    /// exact solution, `e^(-K h) xi + (1 - e^(-K h)) K^-1 g_hat (u - u_raw)`.
    pub fn advance_xi(&self, est: &Estimates, out: &ControlOutput, xi: &Vec2, h: f64) -> Vec2 {
        if !self.augmented_error || self.law != Law::Srasmc {
            return *xi;
        }
        let forcing = est.g * (out.u - out.u_raw);
        Vec2::from_fn(|i, _| {
            let k = self.gains.k[i];
            let a = (-k * h).exp();
            a * xi[i] - (a - 1.0) / k * forcing[i]
        })
    }

    /// One Co-Simulation step of the adaptation: the estimates (see [`Self::adapt_estimates`])
    /// on the augmented error at the step's start, and the auxiliary state `xi`.
    pub fn adapt(
        &self,
        est: &mut Estimates,
        xi: &mut Vec2,
        out: &ControlOutput,
        h: f64,
        det_min: f64,
    ) -> Adaptation {
        let next_xi = self.advance_xi(est, out, xi, h);
        let outcome = self.adapt_estimates(est, &self.adaptation_view(out, xi), h, det_min);
        if next_xi.iter().all(|v| v.is_finite()) {
            *xi = next_xi;
        }
        outcome
    }

    /// Integrate the adaptation law over a step of length `h` under zero-order hold: with `phi`,
    /// `s` and `u` held, the rates are constant, so one Euler update is the exact integral
    /// (with projection, whose rates depend on the estimates, it is Euler's first-order step).
    pub fn adapt_estimates(
        &self,
        est: &mut Estimates,
        out: &ControlOutput,
        h: f64,
        det_min: f64,
    ) -> Adaptation {
        if self.law != Law::Srasmc {
            return Adaptation::DeadZone;
        }
        if self.freeze_when_saturated && out.saturated {
            return Adaptation::FrozenSaturated;
        }
        if out.s.norm() < self.gains.sigma {
            return Adaptation::DeadZone;
        }
        let (dw, dg) = adaptation_rates(&self.gains, self.g_law, &out.phi, &out.s, &out.u);
        let (dw, dg) = match &self.projection {
            Some(p) => p.rates(&self.gains, est, &dw, &dg),
            None => (dw, dg),
        };
        let mut next = Estimates {
            w: est.w + dw * h,
            g: est.g + dg * h,
        };
        if let Some(p) = &self.projection {
            // Euler on the projected rates can step just past the outer ball; the Euclidean
            // projection puts it back, so that the bound holds at every communication point.
            next = p.clamp(&next).0;
        }
        let Estimates { w, g } = next;
        let finite = w.iter().chain(g.iter()).all(|v| v.is_finite());
        let det = g.determinant();
        // The update moves ĝ0 along a straight line over the step; a sign change of the
        // determinant means that line crosses a singular matrix, however large the end value.
        let crosses = det.signum() != est.g.determinant().signum();
        if !finite || det.is_nan() || det.abs() < det_min || crosses {
            return Adaptation::Refused;
        }
        *est = Estimates { w, g };
        Adaptation::Applied
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::hover_voltages;

    fn at_rest() -> (Measurement, RefSample) {
        (Measurement::default(), RefSample::default())
    }

    #[test]
    fn smc_at_rest_on_target_outputs_hover_voltages() {
        let (m, r) = at_rest();
        let out = smc_control(&PlantParams::NOMINAL, &Gains::PAPER, &m, &r).unwrap();
        let hover = hover_voltages(&PlantParams::NOMINAL, 0.0).unwrap();
        assert!((out.u - hover).norm() < 1e-12);
        assert_eq!(out.s, Vec2::zeros());
    }

    #[test]
    fn smc_hand_computed() {
        // theta = 0.1 below a 0.2 target, at rest: e = (-0.1, 0), s = (-1, 0).
        let p = PlantParams::NOMINAL;
        let g = Gains::PAPER;
        let m = Measurement {
            x: Vec2::new(0.1, 0.0),
            dx: Vec2::zeros(),
        };
        let r = RefSample {
            x: Vec2::new(0.2, 0.0),
            ..RefSample::default()
        };
        let out = smc_control(&p, &g, &m, &r).unwrap();
        let jp = p.jp + p.m * p.l * p.l;
        let f_theta = -p.m * p.g * p.l * (0.1f64).cos() / jp;
        // v = f0 + K s + eta sign(s) = (f_theta - 20 - 1, 0)
        let v = Vec2::new(f_theta - 21.0, 0.0);
        let expect = -(g0(&p, 0.1).try_inverse().unwrap() * v);
        assert!((out.u - expect).norm() < 1e-12, "{} vs {}", out.u, expect);
        assert_eq!(out.s, Vec2::new(-1.0, 0.0));
    }

    #[test]
    fn srasmc_with_nominal_estimates_at_zero_pitch_equals_smoothed_smc() {
        // At theta = 0 the estimates equal the true nominal W, g0: the two laws differ only in
        // tanh(s/eps) versus sign(s).
        let p = PlantParams::NOMINAL;
        let g = Gains::PAPER;
        let m = Measurement {
            x: Vec2::new(0.0, 0.05),
            dx: Vec2::new(0.02, -0.01),
        };
        let r = RefSample {
            x: Vec2::new(0.01, 0.0),
            dx: Vec2::new(0.1, 0.0),
            ddx: Vec2::new(0.5, -0.2),
        };
        let est = Estimates::nominal(&p);
        let a = srasmc_control(&est, &g, &m, &r).unwrap();
        let s = a.s;
        let f = f0(&p, &m.x, &m.dx);
        let de = m.dx - r.dx;
        let v = f + g.c.component_mul(&de) - r.ddx
            + g.k.component_mul(&s)
            + s.map(|x| (x / g.epsilon).tanh());
        let expect = -(g0(&p, 0.0).try_inverse().unwrap() * v);
        assert!((a.u - expect).norm() < 1e-12);
    }

    #[test]
    fn clamping_is_applied_and_reported() {
        let m = Measurement {
            x: Vec2::new(-1.0, -2.0),
            dx: Vec2::zeros(),
        };
        let r = RefSample {
            x: Vec2::new(0.3, 0.5),
            ..RefSample::default()
        };
        let out = smc_control(&PlantParams::NOMINAL, &Gains::PAPER, &m, &r).unwrap();
        assert!(out.saturated);
        assert!(out.u.iter().all(|v| v.abs() <= 24.0));
        assert!(out.u.iter().any(|v| v.abs() == 24.0));
    }

    #[test]
    fn adaptation_update_hand_computed() {
        let cfg = ControllerConfig::paper();
        let mut est = Estimates::nominal(&cfg.p_nom);
        let before = est;
        let out = ControlOutput {
            u: Vec2::new(1.0, 2.0),
            u_raw: Vec2::new(1.0, 2.0),
            saturated: false,
            s: Vec2::new(0.1, -0.2),
            e: Vec2::zeros(),
            phi: Vec5::new(1.0, 0.5, 0.0, -0.25, 0.0),
        };
        assert_eq!(
            cfg.adapt_estimates(&mut est, &out, 1e-3, 1e-6),
            Adaptation::Applied
        );
        // dW[i][j] = 1e3 * phi_i * s_j * h
        assert!((est.w[(0, 0)] - before.w[(0, 0)] - 1e3 * 1.0 * 0.1 * 1e-3).abs() < 1e-15);
        assert!((est.w[(3, 1)] - before.w[(3, 1)] - 1e3 * -0.25 * -0.2 * 1e-3).abs() < 1e-15);
        // As printed: dG[i][j] = 2.5 * u_i * s_j * h
        assert!((est.g[(1, 0)] - before.g[(1, 0)] - 2.5 * 2.0 * 0.1 * 1e-3).abs() < 1e-15);
        let mut est2 = before;
        let cfg2 = ControllerConfig {
            g_law: GLaw::Transposed,
            ..cfg
        };
        cfg2.adapt_estimates(&mut est2, &out, 1e-3, 1e-6);
        assert!((est2.g[(1, 0)] - before.g[(1, 0)] - 2.5 * -0.2 * 1.0 * 1e-3).abs() < 1e-15);
    }

    #[test]
    fn dead_zone_stops_adaptation() {
        let cfg = ControllerConfig::paper();
        let mut est = Estimates::nominal(&cfg.p_nom);
        let before = est;
        let out = ControlOutput {
            s: Vec2::new(0.01, 0.015),
            phi: Vec5::repeat(1.0),
            u: Vec2::repeat(1.0),
            ..ControlOutput::default()
        };
        assert!(out.s.norm() < cfg.gains.sigma);
        assert_eq!(
            cfg.adapt_estimates(&mut est, &out, 1e-3, 1e-6),
            Adaptation::DeadZone
        );
        assert_eq!(est, before);
        let out = ControlOutput {
            s: Vec2::new(0.02, 0.0),
            ..out
        };
        assert_eq!(
            cfg.adapt_estimates(&mut est, &out, 1e-3, 1e-6),
            Adaptation::Applied
        );
        assert_ne!(est, before);
    }

    #[test]
    fn freeze_when_saturated() {
        let cfg = ControllerConfig {
            freeze_when_saturated: true,
            ..ControllerConfig::paper()
        };
        let mut est = Estimates::nominal(&cfg.p_nom);
        let out = ControlOutput {
            s: Vec2::new(1.0, 1.0),
            phi: Vec5::repeat(1.0),
            u: Vec2::repeat(24.0),
            saturated: true,
            ..ControlOutput::default()
        };
        assert_eq!(
            cfg.adapt_estimates(&mut est, &out, 1e-3, 1e-6),
            Adaptation::FrozenSaturated
        );
    }

    #[test]
    fn projected_update_is_euler_on_the_projected_rates_then_the_ball() {
        let mut cfg = ControllerConfig::paper();
        let est0 = Estimates::nominal(&cfg.p_nom);
        let p = Projection::new(&est0, 0.5, 0.5, 0.2).unwrap();
        cfg.projection = Some(p);
        let out = ControlOutput {
            u: Vec2::new(10.0, -8.0),
            u_raw: Vec2::new(10.0, -8.0),
            saturated: false,
            s: Vec2::new(0.3, -0.2),
            e: Vec2::zeros(),
            phi: Vec5::new(1.0, 0.5, 0.2, -0.25, 0.1),
        };
        let mut est = est0;
        let mut projected_steps = 0;
        for _ in 0..2000 {
            let before = est;
            assert_eq!(
                cfg.adapt_estimates(&mut est, &out, 1e-3, 1e-6),
                Adaptation::Applied
            );
            let (dw, dg) = adaptation_rates(&cfg.gains, cfg.g_law, &out.phi, &out.s, &out.u);
            let (pw, pg) = p.rates(&cfg.gains, &before, &dw, &dg);
            if (pw - dw).norm() > 0.0 || (pg - dg).norm() > 0.0 {
                projected_steps += 1;
            }
            let (expect, _) = p.clamp(&Estimates {
                w: before.w + pw * 1e-3,
                g: before.g + pg * 1e-3,
            });
            assert_eq!(est, expect);
            assert!((est.w - est0.w).norm() <= 0.5 * (1.0 + 1e-12));
            assert!((est.g - est0.g).norm() <= p.g_radius * (1.0 + 1e-12));
        }
        assert!(projected_steps > 1000, "{projected_steps}");
        // Without projection the same updates leave both balls far behind.
        let mut free = est0;
        let paper = ControllerConfig::paper();
        for _ in 0..2000 {
            paper.adapt_estimates(&mut free, &out, 1e-3, 1e-6);
        }
        assert!((free.w - est0.w).norm() > 10.0);
    }

    fn saturated_output() -> ControlOutput {
        ControlOutput {
            u: Vec2::new(24.0, -24.0),
            u_raw: Vec2::new(31.0, -40.0),
            saturated: true,
            s: Vec2::new(0.4, -0.3),
            e: Vec2::zeros(),
            phi: Vec5::new(1.0, 0.5, 0.2, -0.25, 0.1),
        }
    }

    #[test]
    fn the_auxiliary_state_is_the_exact_solution_of_its_ode_under_hold() {
        let cfg = ControllerConfig {
            augmented_error: true,
            ..ControllerConfig::paper()
        };
        let est = Estimates::nominal(&cfg.p_nom);
        let out = saturated_output();
        let xi0 = Vec2::new(0.05, -0.02);
        let h = 1e-2;
        // Classical RK4 on xi' = xi_rate(xi) with everything else held, in fine steps.
        let mut xi = xi0;
        let n = 1000;
        let dt = h / n as f64;
        for _ in 0..n {
            let k1 = cfg.xi_rate(&est, &out, &xi);
            let k2 = cfg.xi_rate(&est, &out, &(xi + k1 * (dt / 2.0)));
            let k3 = cfg.xi_rate(&est, &out, &(xi + k2 * (dt / 2.0)));
            let k4 = cfg.xi_rate(&est, &out, &(xi + k3 * dt));
            xi += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        }
        let exact = cfg.advance_xi(&est, &out, &xi0, h);
        assert!((exact - xi).norm() < 1e-13, "{exact} vs {xi}");
        // The rate is its definition.
        let rate = est.g * (out.u - out.u_raw) - cfg.gains.k.component_mul(&xi0);
        assert_eq!(cfg.xi_rate(&est, &out, &xi0), rate);
        // Off, or for SMC, xi stays where it is and has no rate.
        for off in [
            ControllerConfig::paper(),
            ControllerConfig {
                law: Law::Smc,
                ..cfg
            },
        ] {
            assert_eq!(off.advance_xi(&est, &out, &xi0, h), xi0);
            assert_eq!(off.xi_rate(&est, &out, &xi0), Vec2::zeros());
        }
    }

    #[test]
    fn the_adaptation_runs_on_the_augmented_error() {
        let cfg = ControllerConfig {
            augmented_error: true,
            ..ControllerConfig::paper()
        };
        let out = saturated_output();
        let xi0 = Vec2::new(0.25, -0.1);
        let mut est = Estimates::nominal(&cfg.p_nom);
        let mut xi = xi0;
        let before = est;
        assert_eq!(
            cfg.adapt(&mut est, &mut xi, &out, 1e-3, 1e-6),
            Adaptation::Applied
        );
        // The estimates moved as eq. (11) with s - xi in place of s ...
        let view = ControlOutput {
            s: out.s - xi0,
            ..out
        };
        let mut expect = before;
        cfg.adapt_estimates(&mut expect, &view, 1e-3, 1e-6);
        assert_eq!(est, expect);
        let mut paper = before;
        ControllerConfig::paper().adapt_estimates(&mut paper, &out, 1e-3, 1e-6);
        assert_ne!(est, paper);
        // ... and xi took its exact step with the estimates of the step's start.
        assert_eq!(xi, cfg.advance_xi(&before, &out, &xi0, 1e-3));
        // An augmented error inside the dead zone stops the adaptation although ||s|| > sigma.
        let mut xi = out.s - Vec2::new(0.001, 0.0);
        let mut est = before;
        assert_eq!(
            cfg.adapt(&mut est, &mut xi, &out, 1e-3, 1e-6),
            Adaptation::DeadZone
        );
        // Unsaturated, xi = 0 stays exactly 0: the law is the paper's, bit for bit.
        let free = ControlOutput {
            u_raw: out.u,
            saturated: false,
            ..out
        };
        let (mut a, mut b) = (before, before);
        let mut xi = Vec2::zeros();
        for _ in 0..100 {
            cfg.adapt(&mut a, &mut xi, &free, 1e-3, 1e-6);
            ControllerConfig::paper().adapt(&mut b, &mut Vec2::zeros(), &free, 1e-3, 1e-6);
        }
        assert_eq!((a, xi), (b, Vec2::zeros()));
    }

    #[test]
    fn singular_update_is_refused() {
        let mut cfg = ControllerConfig::paper();
        cfg.gains.gamma2 = Vec2::new(1e9, 1e9);
        let mut est = Estimates::nominal(&cfg.p_nom);
        let det0 = est.g.determinant().abs();
        // u s^T chosen so that g + h dG is exactly singular in direction of the first column.
        let out = ControlOutput {
            s: Vec2::new(1.0, 0.0),
            phi: Vec5::zeros(),
            u: -est.g.column(0).into_owned() / (1e9 * 1e-3) * 1.0,
            ..ControlOutput::default()
        };
        let r = cfg.adapt_estimates(
            &mut est,
            &out,
            1e-3,
            ControllerConfig::SINGULARITY_FRACTION * det0,
        );
        assert_eq!(r, Adaptation::Refused);
        assert_eq!(est, Estimates::nominal(&cfg.p_nom));
    }

    #[test]
    fn update_crossing_a_singular_matrix_is_refused() {
        let cfg = ControllerConfig::paper();
        let mut est = Estimates::nominal(&cfg.p_nom);
        let det0 = est.g.determinant();
        // Twice the step that would zero the first column: the end matrix has |det| = det0,
        // but the path goes through a singular matrix.
        let out = ControlOutput {
            s: Vec2::new(1.0, 0.0),
            phi: Vec5::zeros(),
            u: -est.g.column(0).into_owned() * 2.0 / (2.5 * 1e-3),
            ..ControlOutput::default()
        };
        let r = cfg.adapt_estimates(
            &mut est,
            &out,
            1e-3,
            ControllerConfig::SINGULARITY_FRACTION * det0.abs(),
        );
        assert_eq!(r, Adaptation::Refused);
        assert_eq!(est.g.determinant(), det0);
    }

    #[test]
    fn sigma_bound_matches_model_facts() {
        assert!((Gains::PAPER.sigma_lower_bound() - 0.0167).abs() < 5e-5);
        assert!(Gains::PAPER.sigma >= Gains::PAPER.sigma_lower_bound());
    }
}
