//! Parameter projection of the estimates: the smooth projection operator of adaptive control
//! (Pomet & Praly 1992; Lavretsky & Wise, *Robust and Adaptive Control*, 2013, section 11.4),
//! onto two balls:
//!
//! - Ŵ within `w_radius` (Frobenius norm) of its initial value, the nominal W: bounded;
//! - ĝ0 within `g_fraction * sigma_min(g0)` of its initial value g0: every matrix in that ball
//!   has `sigma_min(ĝ0) >= (1 - g_fraction) sigma_min(g0) > 0`, since a perturbation of spectral
//!   (hence Frobenius) norm below `sigma_min` cannot make a matrix singular. So ĝ0 stays
//!   invertible by construction, where the singularity rule refuses an update after the fact.
//!
//! For a ball of radius `R` with boundary layer `tolerance` = eps, the convex function
//! `f(θ) = (|θ - c|² - r²) / (R² - r²)`, `r = (1 - eps) R`, is 0 on the inner ball and 1 on the
//! outer sphere. With the adaptation gain `Γ` (diagonal; the rates are `y = Γ x`):
//!
//! `Proj(θ, y) = y - f(θ) Γ∇f (∇fᵀ y) / (∇fᵀ Γ ∇f)` if `f(θ) > 0` and `∇fᵀ y > 0`, else `y`.
//!
//! It is continuous (Lipschitz) in θ and y, so Model Exchange needs no event for it; along it
//! `d/dt f = (1 - f) ∇fᵀ y`, so `f <= 1` is invariant; and for any θ* in the inner ball
//! `(θ - θ*)ᵀ Γ⁻¹ (Proj(θ, y) - y) <= 0`, so the Lyapunov argument of eq. (8)-(9) keeps its sign.
//! Co-Simulation integrates it with one Euler step per communication step and then projects the
//! result onto the outer ball (the Euclidean projection, which moves nothing that the flow keeps
//! inside), so that the bound holds exactly at every communication point.

use crate::control::{Estimates, Gains};
use crate::{Mat2, Mat5x2};
use serde::{Deserialize, Serialize};

/// The projection's sets, fixed when the controller initializes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Projection {
    pub w_center: Mat5x2,
    pub w_radius: f64,
    pub g_center: Mat2,
    pub g_radius: f64,
    pub tolerance: f64,
}

/// The smallest singular value of a 2x2 matrix, from `|det| / sigma_max`.
pub fn sigma_min(g: &Mat2) -> f64 {
    let f2 = g.norm_squared();
    let det = g.determinant();
    let disc = (f2 * f2 - 4.0 * det * det).max(0.0).sqrt();
    let smax = ((f2 + disc) / 2.0).sqrt();
    if smax > 0.0 {
        det.abs() / smax
    } else {
        0.0
    }
}

/// One ball's geometry at θ for the rates y: `f`, `q = ∇fᵀ y` and `b = ∇fᵀ Γ ∇f` up to the
/// common factor `2 / (R² - r²)` of ∇f, which cancels in the operator.
#[derive(Debug, Clone, Copy)]
struct Ball {
    f: f64,
    q: f64,
    b: f64,
    /// `2 / (R² - r²)`: ∇f = den2 * d.
    den2: f64,
    active: bool,
}

fn ball(d: &[f64], y: &[f64], gamma: &[f64], radius: f64, eps: f64) -> Ball {
    let r_in = (1.0 - eps) * radius;
    let den = radius * radius - r_in * r_in;
    let n2: f64 = d.iter().map(|x| x * x).sum();
    let q: f64 = d.iter().zip(y).map(|(a, b)| a * b).sum();
    let b: f64 = d.iter().zip(gamma).map(|(a, g)| a * a * g).sum();
    let f = (n2 - r_in * r_in) / den;
    Ball {
        f,
        q,
        b,
        den2: 2.0 / den,
        active: f > 0.0 && q > 0.0 && b > 0.0,
    }
}

/// `Proj(θ, y)` into `out`.
fn project(d: &[f64], y: &[f64], gamma: &[f64], g: &Ball, out: &mut [f64]) {
    let k = if g.active { g.f * g.q / g.b } else { 0.0 };
    for (((o, yi), di), gi) in out.iter_mut().zip(y).zip(d).zip(gamma) {
        *o = yi - k * gi * di;
    }
}

/// The partial of `Proj(θ, y)` along one known: `dd` is the known's direction in θ (the
/// index of the entry it is, if it is one), `dy` the partial of the rates along it.
fn project_partial(
    d: &[f64],
    y: &[f64],
    gamma: &[f64],
    g: &Ball,
    dd: Option<usize>,
    dy: &[f64],
    out: &mut [f64],
) {
    out.copy_from_slice(dy);
    if !g.active {
        return;
    }
    // With a unit direction e_j: d(n2) = 2 d_j, dq = y_j + dᵀdy, db = 2 Γ_j d_j.
    let (dj, yj, gj) = match dd {
        Some(j) => (
            d.get(j).copied().unwrap_or(0.0),
            y.get(j).copied().unwrap_or(0.0),
            gamma.get(j).copied().unwrap_or(0.0),
        ),
        None => (0.0, 0.0, 0.0),
    };
    let df = g.den2 * dj;
    let dq = yj + d.iter().zip(dy).map(|(a, b)| a * b).sum::<f64>();
    let db = 2.0 * gj * dj;
    let k = g.f * g.q / g.b;
    let dk = (df * g.q + g.f * dq) / g.b - g.f * g.q * db / (g.b * g.b);
    for (i, ((o, di), gi)) in out.iter_mut().zip(d).zip(gamma).enumerate() {
        *o -= dk * gi * di;
        if dd == Some(i) {
            *o -= k * gi;
        }
    }
}

/// The Euclidean projection of θ onto the ball of radius `radius` around the center.
fn clamp(d: &mut [f64], radius: f64) -> bool {
    let n = d.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > radius {
        for x in d.iter_mut() {
            *x *= radius / n;
        }
        true
    } else {
        false
    }
}

/// Γ per entry of Ŵ and ĝ0 (column-major, like the states): the rates of row i are scaled by
/// Gamma1_i and Gamma2_i.
fn gammas(gains: &Gains) -> ([f64; 10], [f64; 4]) {
    let mut gw = [0.0; 10];
    for (k, g) in gw.iter_mut().enumerate() {
        *g = gains.gamma1.get(k % 5).copied().unwrap_or(0.0);
    }
    let mut gg = [0.0; 4];
    for (k, g) in gg.iter_mut().enumerate() {
        *g = gains.gamma2.get(k % 2).copied().unwrap_or(0.0);
    }
    (gw, gg)
}

/// Offsets from the centers and the rates as flat arrays.
struct Flat {
    dw: [f64; 10],
    dg: [f64; 4],
    yw: [f64; 10],
    yg: [f64; 4],
}

impl Projection {
    /// The sets around the initial estimates; `g_fraction` in (0, 1), `tolerance` in (0, 1].
    pub fn new(
        initial: &Estimates,
        w_radius: f64,
        g_fraction: f64,
        tolerance: f64,
    ) -> Result<Self, String> {
        if !(w_radius.is_finite() && w_radius > 0.0) {
            return Err(format!("W_hat_radius = {w_radius} must be > 0"));
        }
        if !(g_fraction > 0.0 && g_fraction < 1.0) {
            return Err(format!(
                "g_hat_radius_fraction = {g_fraction} must be in (0, 1): the ball around g0 must stay short of the singular matrices"
            ));
        }
        if !(tolerance > 0.0 && tolerance <= 1.0) {
            return Err(format!(
                "projection_tolerance = {tolerance} must be in (0, 1]"
            ));
        }
        let smin = sigma_min(&initial.g);
        if !(smin.is_finite() && smin > 0.0) {
            return Err("projection: the nominal g0 is singular".into());
        }
        Ok(Self {
            w_center: initial.w,
            w_radius,
            g_center: initial.g,
            g_radius: g_fraction * smin,
            tolerance,
        })
    }

    fn flat(&self, est: &Estimates, rw: &Mat5x2, rg: &Mat2) -> Flat {
        let mut f = Flat {
            dw: [0.0; 10],
            dg: [0.0; 4],
            yw: [0.0; 10],
            yg: [0.0; 4],
        };
        let ow = est.w - self.w_center;
        let og = est.g - self.g_center;
        f.dw.copy_from_slice(ow.as_slice());
        f.dg.copy_from_slice(og.as_slice());
        f.yw.copy_from_slice(rw.as_slice());
        f.yg.copy_from_slice(rg.as_slice());
        f
    }

    /// The projected rates `Proj(Ŵ, dw)`, `Proj(ĝ0, dg)`.
    pub fn rates(&self, gains: &Gains, est: &Estimates, dw: &Mat5x2, dg: &Mat2) -> (Mat5x2, Mat2) {
        let (gw, gg) = gammas(gains);
        let x = self.flat(est, dw, dg);
        let bw = ball(&x.dw, &x.yw, &gw, self.w_radius, self.tolerance);
        let bg = ball(&x.dg, &x.yg, &gg, self.g_radius, self.tolerance);
        let (mut pw, mut pg) = ([0.0; 10], [0.0; 4]);
        project(&x.dw, &x.yw, &gw, &bw, &mut pw);
        project(&x.dg, &x.yg, &gg, &bg, &mut pg);
        (Mat5x2::from_column_slice(&pw), Mat2::from_column_slice(&pg))
    }

    /// Whether the projection changes the rates here (for the log and the tests).
    pub fn active(&self, gains: &Gains, est: &Estimates, dw: &Mat5x2, dg: &Mat2) -> [bool; 2] {
        let (gw, gg) = gammas(gains);
        let x = self.flat(est, dw, dg);
        [
            ball(&x.dw, &x.yw, &gw, self.w_radius, self.tolerance).active,
            ball(&x.dg, &x.yg, &gg, self.g_radius, self.tolerance).active,
        ]
    }

    /// The estimates projected onto the outer balls (the identity inside them), and whether
    /// anything moved.
    pub fn clamp(&self, est: &Estimates) -> (Estimates, bool) {
        let x = self.flat(est, &Mat5x2::zeros(), &Mat2::zeros());
        let (mut dw, mut dg) = (x.dw, x.dg);
        let moved_w = clamp(&mut dw, self.w_radius);
        let moved_g = clamp(&mut dg, self.g_radius);
        (
            Estimates {
                w: self.w_center + Mat5x2::from_column_slice(&dw),
                g: self.g_center + Mat2::from_column_slice(&dg),
            },
            moved_w || moved_g,
        )
    }

    /// The partials of the projected rates along the knowns, from those of the rates: column
    /// `k` of `d` (rows Ŵ's 10 entries then ĝ0's 4) holds the partials of `(dw, dg)` along
    /// known `k`, and `w_known(k)`, `g_known(k)` say which entry of Ŵ or ĝ0 known k is.
    pub fn rates_jacobian<const K: usize>(
        &self,
        gains: &Gains,
        est: &Estimates,
        (dw, dg): (&Mat5x2, &Mat2),
        d: &mut nalgebra::SMatrix<f64, 14, K>,
        w_known: impl Fn(usize) -> Option<usize>,
        g_known: impl Fn(usize) -> Option<usize>,
    ) {
        let (gw, gg) = gammas(gains);
        let x = self.flat(est, dw, dg);
        let bw = ball(&x.dw, &x.yw, &gw, self.w_radius, self.tolerance);
        let bg = ball(&x.dg, &x.yg, &gg, self.g_radius, self.tolerance);
        if !bw.active && !bg.active {
            return;
        }
        for k in 0..K {
            let mut col = [0.0; 14];
            for (i, c) in col.iter_mut().enumerate() {
                *c = d.get((i, k)).copied().unwrap_or(0.0);
            }
            let (cw, cg) = col.split_at(10);
            let (mut pw, mut pg) = ([0.0; 10], [0.0; 4]);
            project_partial(&x.dw, &x.yw, &gw, &bw, w_known(k), cw, &mut pw);
            project_partial(&x.dg, &x.yg, &gg, &bg, g_known(k), cg, &mut pg);
            for (i, v) in pw.iter().chain(pg.iter()).enumerate() {
                if let Some(e) = d.get_mut((i, k)) {
                    *e = *v;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::PlantParams;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    fn setup() -> (Projection, Gains, Estimates) {
        let est = Estimates::nominal(&PlantParams::NOMINAL);
        let mut gains = Gains::PAPER;
        // Unequal gains, so that the Γ weighting is exercised.
        gains.gamma1 = crate::Vec5::new(1e3, 2e2, 5e2, 1e3, 3e1);
        gains.gamma2 = crate::Vec2::new(2.5, 0.7);
        (Projection::new(&est, 2.0, 0.6, 0.2).unwrap(), gains, est)
    }

    #[test]
    fn sigma_min_is_the_smallest_singular_value() {
        let g = Estimates::nominal(&PlantParams::NOMINAL).g;
        // g^T g's smallest eigenvalue, from the characteristic polynomial.
        let m = g.transpose() * g;
        let (tr, det) = (m.trace(), m.determinant());
        let lmin = (tr - (tr * tr - 4.0 * det).sqrt()) / 2.0;
        assert!((sigma_min(&g) - lmin.sqrt()).abs() < 1e-12);
        assert!((sigma_min(&g) - 0.671).abs() < 1e-3);
    }

    #[test]
    fn the_operator_is_its_definition() {
        let (p, gains, c) = setup();
        let mut seed = 5;
        let (gw, gg) = gammas(&gains);
        let mut active = 0;
        for _ in 0..2000 {
            let est = Estimates {
                w: c.w + Mat5x2::from_fn(|_, _| 1.2 * lcg(&mut seed)),
                g: c.g + Mat2::from_fn(|_, _| 0.4 * lcg(&mut seed)),
            };
            let yw = Mat5x2::from_fn(|i, _| gains.gamma1[i] * lcg(&mut seed));
            let yg = Mat2::from_fn(|i, _| gains.gamma2[i] * lcg(&mut seed));
            let (pw, pg) = p.rates(&gains, &est, &yw, &yg);
            // The definition, written out with matrices.
            for (theta, center, y, proj, gam, radius) in [
                (
                    est.w.as_slice().to_vec(),
                    c.w.as_slice().to_vec(),
                    yw.as_slice().to_vec(),
                    pw.as_slice().to_vec(),
                    gw.to_vec(),
                    p.w_radius,
                ),
                (
                    est.g.as_slice().to_vec(),
                    c.g.as_slice().to_vec(),
                    yg.as_slice().to_vec(),
                    pg.as_slice().to_vec(),
                    gg.to_vec(),
                    p.g_radius,
                ),
            ] {
                let n = theta.len();
                let d = nalgebra::DVector::from_fn(n, |i, _| theta[i] - center[i]);
                let y = nalgebra::DVector::from_vec(y);
                let gam = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(gam));
                let r = (1.0 - p.tolerance) * radius;
                let f = (d.norm_squared() - r * r) / (radius * radius - r * r);
                let grad = &d * (2.0 / (radius * radius - r * r));
                let expect = if f > 0.0 && grad.dot(&y) > 0.0 {
                    active += 1;
                    &y - (&gam * &grad) * (grad.dot(&y) * f / grad.dot(&(&gam * &grad)))
                } else {
                    y.clone()
                };
                for i in 0..n {
                    assert!((proj[i] - expect[i]).abs() <= 1e-9 * (1.0 + expect[i].abs()));
                }
                // Never outward on the outer sphere; the Lyapunov inequality for any θ* inside.
                if f >= 1.0 {
                    assert!(grad.dot(&nalgebra::DVector::from_vec(proj.clone())) <= 1e-9);
                }
                let star = nalgebra::DVector::from_fn(n, |_, _| {
                    0.3 * r * lcg(&mut seed) / (n as f64).sqrt()
                });
                let diff = nalgebra::DVector::from_fn(n, |i, _| proj[i] - y[i]);
                let lyap: f64 = (0..n)
                    .filter(|i| gam[(*i, *i)] > 0.0)
                    .map(|i| (d[i] - star[i]) * diff[i] / gam[(i, i)])
                    .sum();
                assert!(lyap <= 1e-9, "{lyap}");
            }
        }
        assert!(active > 500, "{active} active cases");
    }

    #[test]
    fn the_flow_stays_in_the_outer_ball_and_clamp_is_the_projection() {
        let (p, gains, c) = setup();
        let mut est = c;
        // A constant push outward: Euler on the projected rates, then the clamp.
        let yw = Mat5x2::from_fn(|i, j| gains.gamma1[i] * (1.0 + i as f64 - j as f64));
        let yg = Mat2::new(2.5, -1.0, 0.7, 0.7);
        for _ in 0..20_000 {
            let (pw, pg) = p.rates(&gains, &est, &yw, &yg);
            est.w += pw * 1e-4;
            est.g += pg * 1e-4;
            est = p.clamp(&est).0;
            assert!((est.w - c.w).norm() <= p.w_radius * (1.0 + 1e-12));
            assert!((est.g - c.g).norm() <= p.g_radius * (1.0 + 1e-12));
            assert!(sigma_min(&est.g) >= sigma_min(&c.g) * (1.0 - 0.6) * (1.0 - 1e-9));
        }
        // It got to the boundary layer.
        assert!((est.w - c.w).norm() > (1.0 - p.tolerance) * p.w_radius);
        assert!((est.g - c.g).norm() > (1.0 - p.tolerance) * p.g_radius);
        // Clamp: the identity inside, the nearest point of the sphere outside.
        assert_eq!(p.clamp(&c), (c, false));
        let far = Estimates {
            w: c.w + Mat5x2::repeat(10.0),
            g: c.g + Mat2::repeat(-3.0),
        };
        let (cl, moved) = p.clamp(&far);
        assert!(moved);
        assert!(((cl.w - c.w).norm() - p.w_radius).abs() < 1e-12);
        assert!(((cl.w - c.w).normalize() - (far.w - c.w).normalize()).norm() < 1e-12);
        assert!(((cl.g - c.g).norm() - p.g_radius).abs() < 1e-12);
    }

    #[test]
    fn the_partials_match_central_differences() {
        let (p, gains, c) = setup();
        let mut seed = 9;
        let mut compared = 0;
        for _ in 0..400 {
            let est = Estimates {
                w: c.w + Mat5x2::from_fn(|_, _| 1.0 * lcg(&mut seed)),
                g: c.g + Mat2::from_fn(|_, _| 0.35 * lcg(&mut seed)),
            };
            // Rates depending linearly on 3 extra knowns, plus the 14 estimates as knowns.
            let a = nalgebra::SMatrix::<f64, 14, 3>::from_fn(|_, _| 100.0 * lcg(&mut seed));
            let b0 = nalgebra::SVector::<f64, 14>::from_fn(|_, _| 50.0 * lcg(&mut seed));
            let eval = |e: &Estimates, u: &nalgebra::SVector<f64, 3>| {
                let y = b0 + a * u;
                let yw = Mat5x2::from_column_slice(&y.as_slice()[..10]);
                let yg = Mat2::from_column_slice(&y.as_slice()[10..]);
                let (pw, pg) = p.rates(&gains, e, &yw, &yg);
                let mut out = [0.0; 14];
                out[..10].copy_from_slice(pw.as_slice());
                out[10..].copy_from_slice(pg.as_slice());
                (out, p.active(&gains, e, &yw, &yg), yw, yg)
            };
            let u0 = nalgebra::SVector::<f64, 3>::zeros();
            let (_, act, yw, yg) = eval(&est, &u0);
            let mut d = nalgebra::SMatrix::<f64, 14, 17>::zeros();
            for k in 0..3 {
                for i in 0..14 {
                    d[(i, k)] = a[(i, k)];
                }
            }
            p.rates_jacobian(
                &gains,
                &est,
                (&yw, &yg),
                &mut d,
                |k| (3..13).contains(&k).then(|| k - 3),
                |k| (13..17).contains(&k).then(|| k - 13),
            );
            for k in 0..17 {
                let h = 1e-7;
                let (mut ea, mut eb, mut ua, mut ub) = (est, est, u0, u0);
                if k < 3 {
                    ua[k] += h;
                    ub[k] -= h;
                } else if k < 13 {
                    ea.w.as_mut_slice()[k - 3] += h;
                    eb.w.as_mut_slice()[k - 3] -= h;
                } else {
                    ea.g.as_mut_slice()[k - 13] += h;
                    eb.g.as_mut_slice()[k - 13] -= h;
                }
                let (ra, aa, _, _) = eval(&ea, &ua);
                let (rb, ab, _, _) = eval(&eb, &ub);
                if aa != act || ab != act {
                    continue; // the stencil crosses a switch of the operator
                }
                for i in 0..14 {
                    let fd = (ra[i] - rb[i]) / (2.0 * h);
                    assert!(
                        (d[(i, k)] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "row {i} col {k}: {} vs {fd} (active {act:?})",
                        d[(i, k)]
                    );
                }
                if act[0] || act[1] {
                    compared += 1;
                }
            }
        }
        assert!(compared > 1000, "{compared} active columns compared");
    }

    #[test]
    fn bad_settings_are_refused() {
        let est = Estimates::nominal(&PlantParams::NOMINAL);
        for (w, g, t) in [
            (0.0, 0.5, 0.1),
            (f64::INFINITY, 0.5, 0.1),
            (1.0, 0.0, 0.1),
            (1.0, 1.0, 0.1),
            (1.0, 0.5, 0.0),
            (1.0, 0.5, 1.5),
            (1.0, f64::NAN, 0.1),
        ] {
            assert!(Projection::new(&est, w, g, t).is_err(), "{w} {g} {t}");
        }
        assert!(Projection::new(&est, 1.0, 0.5, 1.0).is_ok());
    }
}
