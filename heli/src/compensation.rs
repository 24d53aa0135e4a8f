//! What a digital controller on a rig can do about the rig: compensate the motors' lag, predict
//! the state over the loop's delay, and stretch a move the amplifiers cannot follow. Each is off
//! by default, and each is a sampled-controller feature: it acts once per sample, from what the
//! controller itself knows (its model of the plant, its own commands, its estimates of the lag).
//! docs/compensation.md derives each for this plant.

use crate::control::{ControllerConfig, Estimates, Law, Measurement};
use crate::plant::{f0, g0, phi};
use crate::reference::{RefKind, RefSample, Reference};
use crate::{Mat2, Vec2};
use serde::{Deserialize, Serialize};

/// The law's own model of the plant, `ddx = F(x, dx) + G(x) w` with `w` what the motors give:
/// SRASMC's current estimates (`W_hat^T phi`, `g_hat`), SMC's nominal `f0`, `g0`.
pub fn model_acceleration(
    cfg: &ControllerConfig,
    est: &Estimates,
    x: &Vec2,
    dx: &Vec2,
    w: &Vec2,
) -> Vec2 {
    match cfg.law {
        Law::Srasmc => est.w.transpose() * phi(x, dx) + est.g * w,
        Law::Smc => f0(&cfg.p_nom, x, dx) + g0(&cfg.p_nom, x[0]) * w,
    }
}

/// The exact solution of `tau w' = u - w` over `dt` with `u` held, per axis (`tau = 0`: `w = u`).
pub fn motor_after(w0: &Vec2, u: &Vec2, tau: &Vec2, dt: f64) -> Vec2 {
    Vec2::from_fn(|i, _| {
        let (w, u, tau) = (w0[i], u[i], tau[i]);
        if tau > 0.0 {
            u + (w - u) * (-dt / tau).exp()
        } else {
            u
        }
    })
}

/// Lag compensation: the lead `C(s) = (1 + tau_hat s) / (1 + tau_f s)` per axis, the proper
/// approximate inverse of the motors' `1 / (1 + tau s)`, discretised by the bilinear transform
/// at the sample period `T` (not prewarped):
/// `y_k = ((1 + a) x_k + (1 - a) x_{k-1} - (1 - b) y_{k-1}) / (1 + b)`, `a = 2 tau_hat / T`,
/// `b = 2 tau_f / T`. It starts at rest on its first input (`y_0 = x_0`). An axis with
/// `tau_hat = 0` passes unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lead {
    a: Vec2,
    b: Vec2,
    x1: Vec2,
    y1: Vec2,
    primed: bool,
}

impl Lead {
    pub fn new(tau_hat: &Vec2, tau_f: f64, period: f64) -> Self {
        let coeff = |tau: f64, f: f64| if tau > 0.0 { 2.0 * f / period } else { 0.0 };
        Self {
            a: tau_hat.map(|tau| coeff(tau, tau)),
            b: tau_hat.map(|tau| coeff(tau, tau_f)),
            x1: Vec2::zeros(),
            y1: Vec2::zeros(),
            primed: false,
        }
    }

    /// The command for the law's output `x`, and the filter after this sample (kept by the
    /// caller once the sample is final).
    pub fn apply(&self, x: &Vec2) -> (Vec2, Self) {
        if !self.primed {
            return (
                *x,
                Self {
                    x1: *x,
                    y1: *x,
                    primed: true,
                    ..*self
                },
            );
        }
        let y = Vec2::from_fn(|i, _| {
            let (a, b) = (self.a[i], self.b[i]);
            if a == 0.0 {
                // No lag on this axis: the input itself (the formula would round it).
                return x[i];
            }
            ((1.0 + a) * x[i] + (1.0 - a) * self.x1[i] - (1.0 - b) * self.y1[i]) / (1.0 + b)
        });
        (
            y,
            Self {
                x1: *x,
                y1: y,
                ..*self
            },
        )
    }
}

/// Delay compensation: the state the law acts on is the state the command will meet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Predictor {
    /// How far ahead the law looks [s]: the output delay plus half the sample period (the
    /// zero-order hold's mean delay).
    pub horizon: f64,
    /// How late the rate estimate is [s]: the velocity filter's group delay at low frequency,
    /// `2 zeta / (2 pi f_c)`, or half a sample for the backward difference; 0 for measured rates.
    pub rate_lag: f64,
}

/// The longest step of the predictor's integration [s].
const PREDICTION_STEP: f64 = 2.5e-4;

impl Predictor {
    /// The measurement the law should act on: the rate estimate moved forward by its own lag,
    /// then the model (`model_acceleration` with the motors' estimated output) integrated over
    /// the horizon by RK4. `motor` is the estimated motor output now, `tau_hat` its lag; the
    /// amplifier receives `queue(k)` during the k-th step of length `h` from now while it gives
    /// `Some`, then `hold` (the command in force). Allocates nothing.
    #[allow(clippy::too_many_arguments)]
    pub fn predict<Q: Fn(usize) -> Option<Vec2>>(
        &self,
        cfg: &ControllerConfig,
        est: &Estimates,
        m: &Measurement,
        motor: &Vec2,
        tau_hat: &Vec2,
        queue: Q,
        h: f64,
        hold: &Vec2,
    ) -> Measurement {
        let accel = |x: &Vec2, dx: &Vec2, w: &Vec2| model_acceleration(cfg, est, x, dx, w);
        let dx = m.dx + accel(&m.x, &m.dx, motor) * self.rate_lag;
        let (mut x, mut dx, mut w) = (m.x, dx, *motor);
        let mut t = 0.0;
        let mut guard = 0usize;
        while t < self.horizon && guard < 100_000 {
            guard += 1;
            // The command is constant over each step of the queue: never integrate across a change.
            let k = if h > 0.0 { (t / h + 1e-9).floor() } else { 0.0 };
            let (u, until) = match (h > 0.0).then(|| queue(k as usize)).flatten() {
                Some(u) => (u, (k + 1.0) * h),
                None => (*hold, self.horizon),
            };
            let dt = (until.min(self.horizon) - t).clamp(1e-12, PREDICTION_STEP);
            // RK4 on (x, dx); the motors follow their exact solution with u held.
            let w_mid = motor_after(&w, &u, tau_hat, 0.5 * dt);
            let w_end = motor_after(&w, &u, tau_hat, dt);
            let k1v = accel(&x, &dx, &w);
            let k1x = dx;
            let k2x = dx + k1v * (0.5 * dt);
            let k2v = accel(&(x + k1x * (0.5 * dt)), &k2x, &w_mid);
            let k3x = dx + k2v * (0.5 * dt);
            let k3v = accel(&(x + k2x * (0.5 * dt)), &k3x, &w_mid);
            let k4x = dx + k3v * dt;
            let k4v = accel(&(x + k3x * dt), &k4x, &w_end);
            x += (k1x + k2x * 2.0 + k3x * 2.0 + k4x) * (dt / 6.0);
            dx += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
            w = w_end;
            t += dt;
        }
        Measurement { x, dx }
    }
}

/// The reference `horizon` ahead: the built-in one evaluated there, an external one extrapolated
/// from its derivatives (`x + H dx + H^2/2 ddx`, `dx + H ddx`).
pub fn reference_ahead(
    source: &Option<Reference>,
    now: &RefSample,
    t: f64,
    horizon: f64,
) -> RefSample {
    match source {
        Some(r) => r.at(t + horizon),
        None => RefSample {
            x: now.x + now.dx * horizon + now.ddx * (0.5 * horizon * horizon),
            dx: now.dx + now.ddx * horizon,
            ddx: now.ddx,
        },
    }
}

/// Samples of a move checked for its voltages.
const FEASIBLE_SAMPLES: usize = 400;
/// The longest stretch tried, as a multiple of the requested duration.
const FEASIBLE_STRETCH: f64 = 64.0;

/// The largest voltage per axis that the nominal model's feedforward
/// `u_ff = g0(x_d)^-1 (ddx_d - f0(x_d, dx_d))` asks for along `r`, plus `tau_hat du_ff/dt` when
/// the motors' lag is compensated (the lead adds it). `None`: `g0` is singular on the way.
pub fn peak_feedforward(cfg: &ControllerConfig, r: &Reference, tau_hat: &Vec2) -> Option<Vec2> {
    let p = &cfg.p_nom;
    let ff = |t: f64| -> Option<Vec2> {
        let s = r.at(t);
        let gi: Mat2 = g0(p, s.x[0]).try_inverse()?;
        Some(gi * (s.ddx - f0(p, &s.x, &s.dx)))
    };
    let dt = r.duration / FEASIBLE_SAMPLES as f64;
    let mut peak = Vec2::zeros();
    // The samples run a little past both ends: at rest before and after the move.
    for k in 0..=FEASIBLE_SAMPLES + 2 {
        let t = r.start + (k as f64 - 1.0) * dt;
        let u = ff(t)?;
        let du = (ff(t + 0.5 * dt)? - ff(t - 0.5 * dt)?) / dt;
        let total = u + tau_hat.component_mul(&du);
        peak = peak.zip_map(&total, |a, b| a.max(b.abs()));
    }
    Some(peak)
}

/// Feasible references: the shortest duration, at least the requested one, for which the
/// minimum-jerk move's feedforward (`peak_feedforward`) stays within `margin V_max` on both axes,
/// by bisection on the duration (the voltages of the move's accelerations fall as 1/T^2; what
/// holds the target does not fall at all). Other kinds of reference are returned unchanged.
pub fn feasible_reference(
    cfg: &ControllerConfig,
    r: &Reference,
    tau_hat: &Vec2,
    margin: f64,
) -> Result<Reference, String> {
    if r.kind != RefKind::MinimumJerk || r.duration <= 0.0 {
        return Ok(*r);
    }
    let limit = cfg.gains.v_max * margin;
    let fits = |duration: f64| -> Result<bool, String> {
        let peak =
            peak_feedforward(cfg, &Reference { duration, ..*r }, tau_hat).ok_or_else(|| {
                "feasible_reference: the nominal g0 is singular along the move".to_string()
            })?;
        Ok(peak.x <= limit.x && peak.y <= limit.y)
    };
    if fits(r.duration)? {
        return Ok(*r);
    }
    let (mut lo, mut hi) = (r.duration, r.duration * FEASIBLE_STRETCH);
    if !fits(hi)? {
        let hold =
            peak_feedforward(cfg, &Reference { duration: hi, ..*r }, tau_hat).unwrap_or_default();
        return Err(format!(
            "feasible_reference: even a {hi} s move needs {:.3} V pitch and {:.3} V yaw, beyond ref_voltage_margin * (Vp_max, Vy_max) = ({:.3}, {:.3}) V: the target cannot be held within the margin",
            hold.x, hold.y, limit.x, limit.y
        ));
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if fits(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(Reference { duration: hi, ..*r })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Gains;
    use crate::plant::PlantParams;

    fn cfg() -> ControllerConfig {
        ControllerConfig::paper()
    }

    #[test]
    fn the_lead_inverts_a_first_order_lag() {
        // A lag of tau driven by the lead of tau_hat = tau follows the lead's input with only
        // the filter's own lag tau_f left: after a step its response is 1 - exp(-t / tau_f)
        // (to the bilinear transform's accuracy), much faster than 1 - exp(-t / tau).
        let (tau, tf, period) = (0.02, 0.002, 1e-4);
        let mut lead = Lead::new(&Vec2::new(tau, 0.0), tf, period);
        let mut w = Vec2::zeros();
        let (_, l) = lead.apply(&Vec2::zeros());
        lead = l;
        let mut out = vec![];
        for _ in 0..200 {
            let (u, l) = lead.apply(&Vec2::new(1.0, 1.0));
            lead = l;
            w = motor_after(&w, &u, &Vec2::new(tau, 0.0), period);
            out.push(w);
        }
        // After 10 ms (five filter constants) the compensated motor is within 1 %; an
        // uncompensated one would be at 1 - exp(-0.5) = 39 %.
        let at = out[99];
        assert!((at.x - 1.0).abs() < 0.01, "{at:?}");
        // tau_hat = 0 on the yaw axis: it passes the input unchanged.
        assert_eq!(at.y, 1.0);
        // The lead's high-frequency gain is tau_hat / tau_f.
        let first = Lead::new(&Vec2::new(tau, 0.0), tf, period)
            .apply(&Vec2::zeros())
            .1;
        let (kick, _) = first.apply(&Vec2::new(1.0, 0.0));
        let bilinear = (1.0 + 2.0 * tau / period) / (1.0 + 2.0 * tf / period);
        assert!((kick.x - bilinear).abs() < 1e-12 && (bilinear / (tau / tf) - 1.0).abs() < 0.03);
    }

    #[test]
    fn the_lead_starts_at_rest_and_keeps_a_constant() {
        let lead = Lead::new(&Vec2::new(0.02, 0.03), 0.004, 2e-3);
        let (y, mut l) = lead.apply(&Vec2::new(1.5, -2.0));
        assert_eq!(y, Vec2::new(1.5, -2.0));
        for _ in 0..10 {
            let (y, n) = l.apply(&Vec2::new(1.5, -2.0));
            l = n;
            assert!((y - Vec2::new(1.5, -2.0)).norm() < 1e-12);
        }
    }

    #[test]
    fn the_predictor_follows_the_model_it_is_given() {
        // SMC's nominal model with the beam released at rest at 0.1 rad and no voltage: the
        // prediction over 20 ms is the model's own free fall, checked against a fine RK4.
        let c = ControllerConfig {
            law: Law::Smc,
            ..cfg()
        };
        let est = Estimates::nominal(&PlantParams::NOMINAL);
        let m = Measurement {
            x: Vec2::new(0.1, 0.0),
            dx: Vec2::zeros(),
        };
        let p = Predictor {
            horizon: 0.02,
            rate_lag: 0.0,
        };
        let got = p.predict(
            &c,
            &est,
            &m,
            &Vec2::zeros(),
            &Vec2::zeros(),
            |_| None,
            0.0,
            &Vec2::zeros(),
        );
        let (mut x, mut dx) = (m.x, m.dx);
        let n = 20_000;
        let dt = 0.02 / n as f64;
        for _ in 0..n {
            let a = model_acceleration(&c, &est, &x, &dx, &Vec2::zeros());
            dx += a * dt;
            x += dx * dt;
        }
        assert!(
            (got.x - x).norm() < 1e-6 && (got.dx - dx).norm() < 1e-4,
            "{got:?} {x:?} {dx:?}"
        );
        // Gravity pulls the beam down: the prediction is not the measurement.
        assert!(got.x[0] < 0.1 - 1e-4);
    }

    #[test]
    fn the_predictor_applies_the_queued_commands_in_order() {
        // A pure double integrator is not this plant; instead compare two queues: the one that
        // pushes later must leave the beam less far along.
        let c = ControllerConfig {
            law: Law::Smc,
            ..cfg()
        };
        let est = Estimates::nominal(&PlantParams::NOMINAL);
        let hover = crate::plant::hover_voltages(&PlantParams::NOMINAL, 0.0).unwrap_or_default();
        let m = Measurement {
            x: Vec2::zeros(),
            dx: Vec2::zeros(),
        };
        let p = Predictor {
            horizon: 0.004,
            rate_lag: 0.0,
        };
        let push = hover + Vec2::new(5.0, 0.0);
        let early = p.predict(
            &c,
            &est,
            &m,
            &hover,
            &Vec2::zeros(),
            |k| (k < 4).then_some(push),
            1e-3,
            &push,
        );
        let late = p.predict(
            &c,
            &est,
            &m,
            &hover,
            &Vec2::zeros(),
            |k| (k < 4).then_some(hover),
            1e-3,
            &push,
        );
        assert!(
            early.dx[0] > 0.0 && late.dx[0].abs() < 1e-9,
            "{early:?} {late:?}"
        );
        // The rate estimate's lag: moved forward by the model's acceleration.
        let lagged = Predictor {
            horizon: 0.0,
            rate_lag: 0.01,
        };
        let moved = lagged.predict(&c, &est, &m, &push, &Vec2::zeros(), |_| None, 0.0, &push);
        let a = model_acceleration(&c, &est, &m.x, &m.dx, &push);
        assert!((moved.dx - a * 0.01).norm() < 1e-15 && moved.x == m.x);
    }

    #[test]
    fn a_feasible_reference_is_the_shortest_within_the_margin() {
        let c = ControllerConfig {
            gains: Gains {
                v_max: Vec2::new(24.0, 6.0),
                ..Gains::PAPER
            },
            ..cfg()
        };
        let r = Reference::paper_default();
        // Within 24 V both ways the paper's 1-s move stays as it is.
        let wide = ControllerConfig {
            gains: Gains::PAPER,
            ..c
        };
        assert_eq!(feasible_reference(&wide, &r, &Vec2::zeros(), 0.9), Ok(r));
        let got = feasible_reference(&c, &r, &Vec2::zeros(), 0.9).unwrap_or(r);
        assert!(got.duration > 1.0, "{got:?}");
        let peak = |d: f64| {
            peak_feedforward(&c, &Reference { duration: d, ..r }, &Vec2::zeros())
                .unwrap_or_default()
        };
        assert!(peak(got.duration).y <= 0.9 * 6.0 && peak(got.duration * 0.99).y > 0.9 * 6.0);
        // The lag's share makes it longer still.
        let lagged = feasible_reference(&c, &r, &Vec2::new(0.02, 0.02), 0.9).unwrap_or(r);
        assert!(lagged.duration > got.duration);
        // A target that cannot be held within the margin is a clear error.
        let tiny = ControllerConfig {
            gains: Gains {
                v_max: Vec2::new(0.1, 24.0),
                ..Gains::PAPER
            },
            ..cfg()
        };
        let e = feasible_reference(&tiny, &r, &Vec2::zeros(), 0.9)
            .err()
            .unwrap_or_default();
        assert!(e.contains("cannot be held"), "{e}");
    }
}
