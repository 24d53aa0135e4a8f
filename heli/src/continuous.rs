//! The continuous-time side of the models: exact partial derivatives of eq. (1) and of the
//! control laws, and the adaptation law of eq. (11) as an ODE with explicit modes.
//!
//! Model Exchange hosts integrate the adaptation themselves, evaluate the right-hand side at
//! trial points that are never accepted, and ask for Jacobians. So everything here is a pure
//! function of its arguments; what Co-Simulation decides per step (dead zone, frozen while
//! saturated, refused near a singular ĝ0) becomes a [`Mode`] that changes only at events.

#[cfg(test)]
use crate::control::Gains;
use crate::control::{
    ControlError, ControlOutput, ControllerConfig, Estimates, GLaw, Law, Measurement,
};
use crate::plant::{phi, Coefficients};
use crate::reference::RefSample;
use crate::{Mat2, Mat5x2, Vec2};
use nalgebra::SMatrix;
use serde::{Deserialize, Serialize};

/// Partial derivatives of eq. (1)'s accelerations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelerationJacobian {
    /// Columns: theta, dtheta, dpsi (psi does not appear in eq. 1).
    pub state: SMatrix<f64, 2, 3>,
    /// Columns: Vp, Vy (the voltages after saturation).
    pub u: Mat2,
}

impl Coefficients {
    /// Exact partials of [`Coefficients::acceleration`] at `(x, dx, u)`; the disturbance enters
    /// with the identity.
    pub fn acceleration_jacobian(&self, x: &Vec2, dx: &Vec2, u: &Vec2) -> AccelerationJacobian {
        let (dtheta, dpsi) = (dx[0], dx[1]);
        let (s, c) = x[0].sin_cos();
        let (sc, c2) = (s * c, c * c - s * s);
        let ml2 = self.ml2;
        let ip = self.inv_pitch_inertia;
        let jy = self.jy + ml2 * c * c;
        let yaw_num =
            self.kyp * u[0] + self.kyy * u[1] - self.dy * dpsi + 2.0 * ml2 * dpsi * dtheta * sc;
        let djy = -2.0 * ml2 * sc;
        AccelerationJacobian {
            state: SMatrix::<f64, 2, 3>::new(
                (self.mgl * s - ml2 * dpsi * dpsi * c2) * ip,
                -self.dp * ip,
                -2.0 * ml2 * dpsi * sc * ip,
                2.0 * ml2 * dpsi * dtheta * c2 / jy - yaw_num * djy / (jy * jy),
                2.0 * ml2 * dpsi * sc / jy,
                (-self.dy + 2.0 * ml2 * dtheta * sc) / jy,
            ),
            u: Mat2::new(self.kpp * ip, self.kpy * ip, self.kyp / jy, self.kyy / jy),
        }
    }
}

/// Partials of the regressor `phi(x, dx)` of eq. (5): columns theta, dtheta, dpsi.
pub fn phi_jacobian(x: &Vec2, dx: &Vec2) -> SMatrix<f64, 5, 3> {
    let (dtheta, dpsi) = (dx[0], dx[1]);
    let (s, c) = x[0].sin_cos();
    let (sc, c2) = (s * c, c * c - s * s);
    SMatrix::<f64, 5, 3>::new(
        -s,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        dpsi * dpsi * c2,
        0.0,
        2.0 * dpsi * sc,
        0.0,
        0.0,
        1.0,
        dpsi * dtheta * c2,
        dpsi * sc,
        dtheta * sc,
    )
}

/// The controller's knowns, in this order: the measurement (theta, psi, dtheta, dpsi), the
/// reference (theta_r, psi_r, dtheta_r, dpsi_r, ddtheta_r, ddpsi_r), then the states Ŵ (10,
/// column-major), ĝ0 (4, column-major) and the augmented error's auxiliary state xi (2).
pub const KNOWNS: usize = 26;
pub const K_MEAS: usize = 0;
pub const K_REF: usize = 4;
pub const K_W: usize = 10;
pub const K_G: usize = 20;
pub const K_XI: usize = 24;

/// d(something 2-vector)/d(knowns).
pub type Row2 = SMatrix<f64, 2, KNOWNS>;

/// The output and its exact partials with respect to [`KNOWNS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputJacobian {
    pub out: ControlOutput,
    /// d u / d knowns (clamped components have zero rows: the clamp is flat there).
    pub du: Row2,
    /// d u_raw / d knowns (before the clamp).
    pub du_raw: Row2,
    /// d s / d knowns.
    pub ds: Row2,
    /// d e / d knowns.
    pub de: Row2,
}

fn s_and_e_partials(c: &Vec2) -> (Row2, Row2) {
    let mut ds = Row2::zeros();
    let mut de = Row2::zeros();
    for i in 0..2 {
        // e = x - x_r, de = dx - dx_r, s = c e + de.
        de[(i, K_MEAS + i)] = 1.0;
        de[(i, K_REF + i)] = -1.0;
        ds[(i, K_MEAS + i)] = c[i];
        ds[(i, K_REF + i)] = -c[i];
        ds[(i, K_MEAS + 2 + i)] = 1.0;
        ds[(i, K_REF + 2 + i)] = -1.0;
    }
    (ds, de)
}

impl ControllerConfig {
    /// [`ControllerConfig::output`] with its exact partial derivatives.
    ///
    /// Both laws have the form `G u_raw = -(F(x) + c de - ddx_r + K s + eta sw(s))`: the partials
    /// follow from differentiating that identity, `G du_raw = -(dF + dG u_raw + ...)`. The
    /// switching term of SMC, `sign(s)`, has derivative zero wherever it is defined.
    pub fn output_jacobian(
        &self,
        est: &Estimates,
        m: &Measurement,
        r: &RefSample,
    ) -> Result<OutputJacobian, ControlError> {
        let out = self.output(est, m, r)?;
        let g = &self.gains;
        let (ds, de) = s_and_e_partials(&g.c);
        // d(c de)/d knowns: c_i on dtheta_i, -c_i on dtheta_r,i.
        let mut dcde = Row2::zeros();
        for i in 0..2 {
            dcde[(i, K_MEAS + 2 + i)] = g.c[i];
            dcde[(i, K_REF + 2 + i)] = -g.c[i];
        }
        let mut dddr = Row2::zeros();
        dddr[(0, K_REF + 4)] = 1.0;
        dddr[(1, K_REF + 5)] = 1.0;
        // Gain of the switching term along s.
        let sw_gain = match self.law {
            Law::Srasmc => out.s.map(|si| {
                let t = (si / g.epsilon).tanh();
                g.eta * (1.0 - t * t) / g.epsilon
            }),
            Law::Smc => Vec2::zeros(),
        };
        let reach = g.k + sw_gain;
        let mut dv = dcde - dddr;
        for i in 0..2 {
            for k in 0..KNOWNS {
                dv[(i, k)] += reach[i] * ds[(i, k)];
            }
        }
        let (gain, u_raw) = match self.law {
            Law::Srasmc => {
                let ph = phi(&m.x, &m.dx);
                let jphi = est.w.transpose() * phi_jacobian(&m.x, &m.dx);
                let v = est.w.transpose() * ph + g.c.component_mul(&(m.dx - r.dx)) - r.ddx
                    + g.k.component_mul(&out.s)
                    + out.s.map(|si| (si / g.epsilon).tanh()) * g.eta;
                let gi = est.g.try_inverse().ok_or(ControlError::SingularGain)?;
                let u_raw = -(gi * v);
                add_state_columns(&mut dv, &jphi);
                // d(W^T phi)_j / d W_ij = phi_i (column-major: W_ij at i + 5 j).
                for j in 0..2 {
                    for i in 0..5 {
                        dv[(j, K_W + i + 5 * j)] += ph[i];
                    }
                }
                // d(G u_raw)/d G_ab = e_a u_raw_b (column-major: G_ab at a + 2 b).
                for b in 0..2 {
                    for a in 0..2 {
                        dv[(a, K_G + a + 2 * b)] += u_raw[b];
                    }
                }
                (est.g, u_raw)
            }
            Law::Smc => {
                let k = Coefficients::of(&self.p_nom);
                let g0 = crate::plant::g0(&self.p_nom, m.x[0]);
                let gi = g0.try_inverse().ok_or(ControlError::SingularGain)?;
                let sw = out.s.map(|si| {
                    if si > 0.0 {
                        1.0
                    } else if si < 0.0 {
                        -1.0
                    } else {
                        0.0
                    }
                });
                let v = crate::plant::f0(&self.p_nom, &m.x, &m.dx)
                    + g.c.component_mul(&(m.dx - r.dx))
                    - r.ddx
                    + g.k.component_mul(&out.s)
                    + sw * g.eta;
                let u_raw = -(gi * v);
                // d(f0 + g0 u_raw)/d state at fixed u_raw is eq. (1)'s state Jacobian.
                let ja = k.acceleration_jacobian(&m.x, &m.dx, &u_raw);
                add_state_columns(&mut dv, &ja.state);
                (g0, u_raw)
            }
        };
        let gi = gain.try_inverse().ok_or(ControlError::SingularGain)?;
        let du_raw = -(gi * dv);
        let mut du = du_raw;
        for i in 0..2 {
            if u_raw[i].abs() > g.v_max[i] {
                du.row_mut(i).fill(0.0);
            }
        }
        Ok(OutputJacobian {
            out,
            du,
            du_raw,
            ds,
            de,
        })
    }

    /// [`ControllerConfig::adaptation_view`] with its partials: with `augmented_error` the
    /// sliding variable the adaptation sees is `s - xi`.
    pub fn adaptation_view_jacobian(&self, j: &OutputJacobian, xi: &Vec2) -> OutputJacobian {
        let mut v = *j;
        v.out = self.adaptation_view(&j.out, xi);
        if self.augmented_error {
            for i in 0..2 {
                v.ds[(i, K_XI + i)] -= 1.0;
            }
        }
        v
    }

    /// Partials of [`ControllerConfig::xi_rate`], `-K xi + g_hat (u - u_raw)`, along the knowns.
    pub fn xi_rate_jacobian(&self, est: &Estimates, j: &OutputJacobian) -> Row2 {
        let mut d = Row2::zeros();
        if !self.augmented_error || self.law != Law::Srasmc {
            return d;
        }
        let du = j.out.u - j.out.u_raw;
        d += est.g * (j.du - j.du_raw);
        for a in 0..2 {
            d[(a, K_XI + a)] -= self.gains.k[a];
            // d(g_hat du)_a / d g_hat_ab = du_b (column-major: g_hat_ab at a + 2 b).
            for b in 0..2 {
                d[(a, K_G + a + 2 * b)] += du[b];
            }
        }
        d
    }
}

impl OutputJacobian {
    /// A held output (a sampled controller between its samples): it depends on nothing.
    pub fn held(out: ControlOutput) -> Self {
        Self {
            out,
            du: Row2::zeros(),
            du_raw: Row2::zeros(),
            ds: Row2::zeros(),
            de: Row2::zeros(),
        }
    }
}

/// Add `j` (columns theta, dtheta, dpsi) into the measurement columns of `dv`.
fn add_state_columns(dv: &mut Row2, j: &SMatrix<f64, 2, 3>) {
    for i in 0..2 {
        dv[(i, K_MEAS)] += j[(i, 0)];
        dv[(i, K_MEAS + 2)] += j[(i, 1)];
        dv[(i, K_MEAS + 3)] += j[(i, 2)];
    }
}

/// Why adaptation is off between two events (Model Exchange), mirroring
/// [`crate::control::Adaptation`] of the Co-Simulation step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Mode {
    /// `||s|| >= sigma`: the rates of eq. (11) act.
    Adapting,
    /// `||s|| < sigma`, or the law is SMC.
    #[default]
    DeadZone,
    /// The output is clamped and `freeze_when_saturated` is set.
    FrozenSaturated,
    /// `sign0 det(ĝ0)` reached the guard `det_min`; adaptation stays off until the rates would
    /// move ĝ0 away from the singular matrices again.
    Refused,
}

/// Number of event indicators of the continuous adaptation.
pub const EVENT_INDICATORS: usize = 4;

/// The continuous-time adaptation of eq. (11) with its switching conditions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousAdaptation<'a> {
    pub cfg: &'a ControllerConfig,
    /// `|det ĝ0|` guard and the sign of the initial determinant.
    pub det_min: f64,
    pub det_sign: f64,
    /// Width of the ramp over which the rates grow from 0 at `||s|| = sigma` to their full value
    /// at `||s|| = sigma + ramp`; 0 is the hard dead zone of eq. (11), switched by state events.
    pub ramp: f64,
}

/// `d/dt det(G)` along the rate `dg`: `tr(adj(G) dG)`.
fn det_rate(g: &Mat2, dg: &Mat2) -> f64 {
    g[(1, 1)] * dg[(0, 0)] - g[(1, 0)] * dg[(0, 1)] - g[(0, 1)] * dg[(1, 0)]
        + g[(0, 0)] * dg[(1, 1)]
}

impl ContinuousAdaptation<'_> {
    /// The rates that would act if adaptation were on (no dead zone).
    fn raw_rates(&self, out: &ControlOutput) -> (Mat5x2, Mat2) {
        let g = &self.cfg.gains;
        let dw = g.gamma1.component_mul(&out.phi) * out.s.transpose();
        let dg = match self.cfg.g_law {
            GLaw::AsPrinted => g.gamma2.component_mul(&out.u) * out.s.transpose(),
            GLaw::Transposed => g.gamma2.component_mul(&out.s) * out.u.transpose(),
        };
        (dw, dg)
    }

    /// The dead-zone factor: 0 inside, 1 beyond the ramp, linear on it (a step at sigma when
    /// the ramp is 0, where the mode switches instead).
    fn factor(&self, s_norm: f64) -> f64 {
        if self.ramp > 0.0 {
            ((s_norm - self.cfg.gains.sigma) / self.ramp).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// The rates in `mode`, projected if the configuration says so.
    pub fn rates(&self, mode: Mode, est: &Estimates, out: &ControlOutput) -> (Mat5x2, Mat2) {
        if mode == Mode::Adapting {
            let (dw, dg) = self.raw_rates(out);
            let f = self.factor(out.s.norm());
            let (dw, dg) = (dw * f, dg * f);
            match &self.cfg.projection {
                Some(p) => p.rates(&self.cfg.gains, est, &dw, &dg),
                None => (dw, dg),
            }
        } else {
            (Mat5x2::zeros(), Mat2::zeros())
        }
    }

    /// Event indicators; a sign change of any of them is a state event after which [`Self::mode`]
    /// is re-evaluated. `u_raw` is the output before clamping.
    /// 0: `||s|| - sigma` (constant 1 with a ramp: the rates are then continuous in s); 1, 2:
    /// `V_max - |u_raw_i|` (constant 1 unless `freeze_when_saturated`); 3: `sign0 det ĝ0 -
    /// det_min`, or while refused the rate of `sign0 det ĝ0`.
    pub fn indicators(
        &self,
        mode: Mode,
        est: &Estimates,
        out: &ControlOutput,
        u_raw: &Vec2,
    ) -> [f64; EVENT_INDICATORS] {
        let g = &self.cfg.gains;
        let (z1, z2) = if self.cfg.freeze_when_saturated {
            (g.v_max[0] - u_raw[0].abs(), g.v_max[1] - u_raw[1].abs())
        } else {
            (1.0, 1.0)
        };
        let z3 = if mode == Mode::Refused {
            self.det_sign * det_rate(&est.g, &self.raw_rates(out).1)
        } else {
            self.det_sign * est.g.determinant() - self.det_min
        };
        let z0 = if self.ramp > 0.0 {
            1.0
        } else {
            out.s.norm() - g.sigma
        };
        [z0, z1, z2, z3]
    }

    /// The mode from the current values (at initialization and at every event), given the mode
    /// before the event (which decides whether a refused adaptation may resume).
    pub fn mode(&self, before: Mode, est: &Estimates, out: &ControlOutput) -> Mode {
        let g = &self.cfg.gains;
        if self.cfg.law != Law::Srasmc {
            return Mode::DeadZone;
        }
        if self.cfg.freeze_when_saturated && out.saturated {
            return Mode::FrozenSaturated;
        }
        if self.ramp <= 0.0 && out.s.norm() < g.sigma {
            return Mode::DeadZone;
        }
        let margin = self.det_sign * est.g.determinant() - self.det_min;
        let rate = self.det_sign * det_rate(&est.g, &self.raw_rates(out).1);
        let at_guard = margin <= 0.0 || (before == Mode::Refused && margin <= self.det_min);
        if at_guard && rate <= 0.0 {
            Mode::Refused
        } else {
            Mode::Adapting
        }
    }

    /// Partials of the rates with respect to [`KNOWNS`], in `mode`: rows are Ŵ's 10 entries then
    /// ĝ0's 4 (column-major, like the states).
    pub fn rates_jacobian(
        &self,
        mode: Mode,
        est: &Estimates,
        j: &OutputJacobian,
        m: &Measurement,
    ) -> SMatrix<f64, 14, KNOWNS> {
        let mut d = self.unprojected_rates_jacobian(mode, j, m);
        self.project_partials(mode, est, &j.out, &mut d);
        d
    }

    /// Turn the partials `d` of the rates into those of the projected rates.
    fn project_partials(
        &self,
        mode: Mode,
        est: &Estimates,
        out: &ControlOutput,
        d: &mut SMatrix<f64, 14, KNOWNS>,
    ) {
        if let (Mode::Adapting, Some(p)) = (mode, &self.cfg.projection) {
            let (dw, dg) = self.raw_rates(out);
            let f = self.factor(out.s.norm());
            p.rates_jacobian(
                &self.cfg.gains,
                est,
                (&(dw * f), &(dg * f)),
                d,
                |k| (K_W..K_G).contains(&k).then(|| k - K_W),
                |k| (K_G..K_XI).contains(&k).then(|| k - K_G),
            );
        }
    }

    /// Partials of the rates when the output they are computed from is held: only the
    /// projection makes them depend on the estimates.
    pub fn held_rates_jacobian(
        &self,
        mode: Mode,
        est: &Estimates,
        out: &ControlOutput,
    ) -> SMatrix<f64, 14, KNOWNS> {
        let mut d = SMatrix::<f64, 14, KNOWNS>::zeros();
        self.project_partials(mode, est, out, &mut d);
        d
    }

    fn unprojected_rates_jacobian(
        &self,
        mode: Mode,
        j: &OutputJacobian,
        m: &Measurement,
    ) -> SMatrix<f64, 14, KNOWNS> {
        let mut d = SMatrix::<f64, 14, KNOWNS>::zeros();
        if mode != Mode::Adapting {
            return d;
        }
        let g = &self.cfg.gains;
        let out = &j.out;
        let f = self.factor(out.s.norm());
        if f == 0.0 {
            return d;
        }
        let jphi = phi_jacobian(&m.x, &m.dx);
        let cols = [K_MEAS, K_MEAS + 2, K_MEAS + 3];
        // dW_ij = Gamma1_i phi_i s_j.
        for jj in 0..2 {
            for i in 0..5 {
                let row = i + 5 * jj;
                for k in 0..KNOWNS {
                    d[(row, k)] = g.gamma1[i] * out.phi[i] * j.ds[(jj, k)];
                }
                for (c, col) in cols.iter().enumerate() {
                    d[(row, *col)] += g.gamma1[i] * jphi[(i, c)] * out.s[jj];
                }
            }
        }
        // dG_ab = Gamma2_a u_a s_b (as printed) or Gamma2_a s_a u_b (transposed).
        for b in 0..2 {
            for a in 0..2 {
                let row = 10 + a + 2 * b;
                for k in 0..KNOWNS {
                    d[(row, k)] = match self.cfg.g_law {
                        GLaw::AsPrinted => {
                            g.gamma2[a] * (j.du[(a, k)] * out.s[b] + out.u[a] * j.ds[(b, k)])
                        }
                        GLaw::Transposed => {
                            g.gamma2[a] * (j.ds[(a, k)] * out.u[b] + out.s[a] * j.du[(b, k)])
                        }
                    };
                }
            }
        }
        // On the ramp: d(f r) = f dr + r df, df = (s^T ds / ||s||) / ramp.
        let s_norm = out.s.norm();
        if f < 1.0 && s_norm > 0.0 {
            let (dw, dg) = self.raw_rates(out);
            let raw: Vec<f64> = dw.iter().chain(dg.iter()).copied().collect();
            let dn = (out.s.transpose() * j.ds) / (s_norm * self.ramp);
            for (row, r) in raw.iter().enumerate() {
                for k in 0..KNOWNS {
                    d[(row, k)] = f * d[(row, k)] + r * dn[(0, k)];
                }
            }
        }
        d
    }
}

/// The output before clamping (for the saturation indicators).
pub fn unclamped(
    cfg: &ControllerConfig,
    est: &Estimates,
    m: &Measurement,
    r: &RefSample,
) -> Result<Vec2, ControlError> {
    let mut c = *cfg;
    c.gains.v_max = Vec2::repeat(f64::INFINITY);
    c.output(est, m, r).map(|o| o.u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::PlantParams;
    use crate::reference::Reference;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    #[test]
    fn plant_jacobian_matches_central_differences() {
        let mut seed = 3;
        for p in [PlantParams::NOMINAL, PlantParams::NOMINAL.varied()] {
            let k = Coefficients::of(&p);
            for _ in 0..200 {
                let x = Vec2::new(1.4 * lcg(&mut seed), 3.0 * lcg(&mut seed));
                let dx = Vec2::new(4.0 * lcg(&mut seed), 4.0 * lcg(&mut seed));
                let u = Vec2::new(20.0 * lcg(&mut seed), 20.0 * lcg(&mut seed));
                let j = k.acceleration_jacobian(&x, &dx, &u);
                let f = |x: Vec2, dx: Vec2, u: Vec2| k.acceleration(&x, &dx, &u, &Vec2::zeros());
                let h = 1e-6;
                let e0 = Vec2::new(h, 0.0);
                let e1 = Vec2::new(0.0, h);
                let cols = [
                    (f(x + e0, dx, u) - f(x - e0, dx, u)) / (2.0 * h),
                    (f(x, dx + e0, u) - f(x, dx - e0, u)) / (2.0 * h),
                    (f(x, dx + e1, u) - f(x, dx - e1, u)) / (2.0 * h),
                ];
                for (c, fd) in cols.iter().enumerate() {
                    let exact = j.state.column(c);
                    assert!(
                        (exact - fd).norm() < 1e-6 * (1.0 + fd.norm()),
                        "col {c}: {exact} vs {fd}"
                    );
                }
                let fu0 = (f(x, dx, u + e0) - f(x, dx, u - e0)) / (2.0 * h);
                assert!((j.u.column(0) - fu0).norm() < 1e-8);
                // psi does not appear.
                assert_eq!(f(x + e1, dx, u), f(x, dx, u));
            }
        }
    }

    /// Knowns as a flat vector, and back.
    fn pack(m: &Measurement, r: &RefSample, est: &Estimates, xi: &Vec2) -> [f64; KNOWNS] {
        let mut v = [0.0; KNOWNS];
        let src = [
            m.x[0], m.x[1], m.dx[0], m.dx[1], r.x[0], r.x[1], r.dx[0], r.dx[1], r.ddx[0], r.ddx[1],
        ];
        v[..10].copy_from_slice(&src);
        v[10..20].copy_from_slice(est.w.as_slice());
        v[20..24].copy_from_slice(est.g.as_slice());
        v[24..].copy_from_slice(xi.as_slice());
        v
    }

    fn unpack(v: &[f64; KNOWNS]) -> (Measurement, RefSample, Estimates, Vec2) {
        (
            Measurement {
                x: Vec2::new(v[0], v[1]),
                dx: Vec2::new(v[2], v[3]),
            },
            RefSample {
                x: Vec2::new(v[4], v[5]),
                dx: Vec2::new(v[6], v[7]),
                ddx: Vec2::new(v[8], v[9]),
            },
            Estimates {
                w: Mat5x2::from_column_slice(&v[10..20]),
                g: Mat2::from_column_slice(&v[20..24]),
            },
            Vec2::new(v[24], v[25]),
        )
    }

    fn check_law(cfg: ControllerConfig, ramp: f64, seed: &mut u64) {
        let est0 = Estimates::nominal(&cfg.p_nom);
        let ad = ContinuousAdaptation {
            cfg: &cfg,
            det_min: 1e-6,
            det_sign: 1.0,
            ramp,
        };
        let reference = Reference::paper_default();
        let mut checked = 0;
        let mut projected = 0;
        let mut saturated = 0;
        for _ in 0..300 {
            let m = Measurement {
                x: Vec2::new(0.5 * lcg(seed), 0.8 * lcg(seed)),
                dx: Vec2::new(lcg(seed), lcg(seed)),
            };
            let r = reference.at(0.5 + 0.5 * lcg(seed));
            let mut est = est0;
            est.w += Mat5x2::from_fn(|_, _| 0.05 * lcg(seed));
            est.g += Mat2::from_fn(|_, _| 0.05 * lcg(seed));
            let xi = Vec2::new(0.05 * lcg(seed), 0.05 * lcg(seed));
            let j = cfg.output_jacobian(&est, &m, &r).unwrap();
            let x0 = pack(&m, &r, &est, &xi);
            // Whether the projection acts (on Ŵ, on ĝ0) at a point.
            let projecting = |e: &Estimates, o: &ControlOutput| match &cfg.projection {
                Some(p) => {
                    let (dw, dg) = ad.raw_rates(o);
                    let f = ad.factor(o.s.norm());
                    p.active(&cfg.gains, e, &(dw * f), &(dg * f))
                }
                None => [false; 2],
            };
            let rates = |v: &[f64; KNOWNS]| {
                let (m, r, e, xi) = unpack(v);
                let o = cfg.output(&e, &m, &r).unwrap();
                let view = cfg.adaptation_view(&o, &xi);
                let (dw, dg) = ad.rates(Mode::Adapting, &e, &view);
                (o, dw, dg, projecting(&e, &view), cfg.xi_rate(&e, &o, &xi))
            };
            let jv = cfg.adaptation_view_jacobian(&j, &xi);
            let here = projecting(&est, &jv.out);
            let jxi = cfg.xi_rate_jacobian(&est, &j);
            if j.out.saturated {
                saturated += 1;
            }
            if here.iter().any(|a| *a) {
                projected += 1;
            }
            let jr = ad.rates_jacobian(Mode::Adapting, &est, &jv, &m);
            for k in 0..KNOWNS {
                let h = 1e-7 * (1.0 + x0[k].abs());
                let (mut a, mut b) = (x0, x0);
                a[k] += h;
                b[k] -= h;
                let (oa, wa, ga, pa, xa) = rates(&a);
                let (ob, wb, gb, pb, xb) = rates(&b);
                // Skip points where the clamp, sign(s) or the projection switches inside the
                // stencil.
                if oa.saturated != ob.saturated || oa.saturated != j.out.saturated {
                    continue;
                }
                if pa != here || pb != here {
                    continue;
                }
                if cfg.law == Law::Smc && oa.s.map(f64::signum) != ob.s.map(f64::signum) {
                    continue;
                }
                let fd = (oa.u - ob.u) / (2.0 * h);
                let ex = j.du.column(k);
                assert!(
                    (ex - fd).norm() < 1e-5 * (1.0 + fd.norm()),
                    "{:?} du col {k}: {ex} vs {fd}",
                    cfg.law
                );
                let fds = (oa.s - ob.s) / (2.0 * h);
                assert!((j.ds.column(k) - fds).norm() < 1e-6 * (1.0 + fds.norm()));
                let fde = (oa.e - ob.e) / (2.0 * h);
                assert!((j.de.column(k) - fde).norm() < 1e-6 * (1.0 + fde.norm()));
                let fdw = (wa - wb) / (2.0 * h);
                let fdg = (ga - gb) / (2.0 * h);
                for i in 0..10 {
                    let fd = fdw.as_slice()[i];
                    assert!(
                        (jr[(i, k)] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "dW row {i} col {k}: {} vs {fd}",
                        jr[(i, k)]
                    );
                }
                for i in 0..4 {
                    let fd = fdg.as_slice()[i];
                    assert!(
                        (jr[(10 + i, k)] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "dG row {i} col {k}: {} vs {fd}",
                        jr[(10 + i, k)]
                    );
                }
                let fdx = (xa - xb) / (2.0 * h);
                assert!(
                    (jxi.column(k) - fdx).norm() < 1e-5 * (1.0 + fdx.norm()),
                    "dxi col {k}: {} vs {fdx}",
                    jxi.column(k)
                );
                checked += 1;
            }
        }
        assert!(checked > 3000, "{checked} columns compared");
        if cfg.projection.is_some() {
            assert!(projected > 30, "the projection acted at {projected} points");
        }
        if cfg.augmented_error {
            assert!(saturated > 30, "{saturated} saturated points");
        }
    }

    fn both_g_laws_and_ramps(cfg: ControllerConfig, seed: &mut u64) {
        for ramp in [0.0, 0.5] {
            for g_law in [GLaw::AsPrinted, GLaw::Transposed] {
                check_law(ControllerConfig { g_law, ..cfg }, ramp, seed);
            }
        }
    }

    #[test]
    fn controller_jacobians_match_central_differences() {
        let mut seed = 11;
        let mut cfg = ControllerConfig::paper();
        // A ramp wide enough that many samples land on it.
        both_g_laws_and_ramps(cfg, &mut seed);
        // Projection onto balls small enough that the random estimates reach their boundary
        // layers.
        let est0 = Estimates::nominal(&cfg.p_nom);
        cfg.projection = Some(crate::projection::Projection::new(&est0, 0.12, 0.1, 0.5).unwrap());
        both_g_laws_and_ramps(cfg, &mut seed);
        // The augmented error, with limits low enough that many points saturate (and with
        // the projection, which then acts on the augmented error's rates).
        cfg.augmented_error = true;
        cfg.gains.v_max = Vec2::new(3.0, 2.0);
        both_g_laws_and_ramps(cfg, &mut seed);
        cfg.projection = None;
        check_law(cfg, 0.0, &mut seed);
        cfg.augmented_error = false;
        cfg.gains.v_max = Gains::PAPER.v_max;
        cfg.law = Law::Smc;
        check_law(cfg, 0.0, &mut seed);
    }

    #[test]
    fn modes_follow_the_cosimulation_rules() {
        let cfg = ControllerConfig::paper();
        let est = Estimates::nominal(&cfg.p_nom);
        let det = est.g.determinant();
        let ad = ContinuousAdaptation {
            cfg: &cfg,
            det_min: 1e-3 * det.abs(),
            det_sign: det.signum(),
            ramp: 0.0,
        };
        let mut out = ControlOutput {
            s: Vec2::new(0.001, 0.0),
            ..ControlOutput::default()
        };
        assert_eq!(ad.mode(Mode::Adapting, &est, &out), Mode::DeadZone);
        out.s = Vec2::new(0.5, 0.0);
        out.u = Vec2::new(1.0, 1.0);
        assert_eq!(ad.mode(Mode::DeadZone, &est, &out), Mode::Adapting);
        out.saturated = true;
        assert_eq!(ad.mode(Mode::DeadZone, &est, &out), Mode::Adapting);
        let frozen = ControllerConfig {
            freeze_when_saturated: true,
            ..cfg
        };
        let ad2 = ContinuousAdaptation {
            cfg: &frozen,
            det_min: ad.det_min,
            det_sign: ad.det_sign,
            ramp: 0.0,
        };
        assert_eq!(ad2.mode(Mode::DeadZone, &est, &out), Mode::FrozenSaturated);
        // A nearly singular estimate whose rate drives it further down is refused.
        let sing = Estimates {
            g: Mat2::new(1.0, 1.0, 1.0, 1.0 + 1e-9),
            ..est
        };
        let out = ControlOutput {
            s: Vec2::new(0.5, 0.5),
            u: Vec2::new(1.0, -1.0),
            ..ControlOutput::default()
        };
        let ad3 = ContinuousAdaptation {
            cfg: &ControllerConfig::paper(),
            det_min: 1e-3,
            det_sign: 1.0,
            ramp: 0.0,
        };
        let rate = det_rate(&sing.g, &ad3.raw_rates(&out).1);
        let expect = if rate <= 0.0 {
            Mode::Refused
        } else {
            Mode::Adapting
        };
        assert_eq!(ad3.mode(Mode::Adapting, &sing, &out), expect);
        let z = ad3.indicators(Mode::Adapting, &sing, &out, &out.u);
        assert!(z[3] < 0.0);
    }

    #[test]
    fn det_rate_is_the_derivative_of_the_determinant() {
        let g = Mat2::new(1.2, -0.3, 0.7, 0.4);
        let dg = Mat2::new(0.1, 0.5, -0.2, 0.3);
        let h = 1e-6;
        let fd = ((g + dg * h).determinant() - (g - dg * h).determinant()) / (2.0 * h);
        assert!((det_rate(&g, &dg) - fd).abs() < 1e-8);
    }
}
