//! Integration of eq. (1) over one communication step with the inputs held (zero-order hold).

use crate::plant::Coefficients;
use crate::rig::{Actuator, PitchStop};
use crate::Vec2;
use serde::{Deserialize, Serialize};

/// Plant state `[theta, psi, dtheta, dpsi]` split into angles and rates.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlantState {
    pub x: Vec2,
    pub dx: Vec2,
}

/// `d(t) = amp * sin(omega t)` on both channels: the paper's disturbance, evaluated at every
/// integrator stage rather than held, because it is part of the plant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SineDisturbance {
    pub amp: Vec2,
    pub omega: f64,
}

impl SineDisturbance {
    /// Whether it is off (both amplitudes zero): then it does not depend on time.
    pub fn is_zero(&self) -> bool {
        self.amp.x == 0.0 && self.amp.y == 0.0
    }

    pub fn at(&self, t: f64) -> Vec2 {
        if self.is_zero() {
            // The common case (no disturbance): no trigonometry in the integrator's inner loop.
            return Vec2::zeros();
        }
        self.amp * (self.omega * t).sin()
    }
}

/// Everything that is constant over one step.
#[derive(Debug, Clone, Copy)]
pub struct StepInputs<'a> {
    /// Eq. (1)'s coefficients of the plant's parameters, computed once by the caller (they
    /// change only with the parameters).
    pub coef: &'a Coefficients,
    /// Held voltages (already saturated).
    pub u: Vec2,
    /// Held external disturbance input.
    pub d_ext: Vec2,
    pub d_int: &'a SineDisturbance,
}

impl StepInputs<'_> {
    /// Total disturbance at `t`.
    fn d(&self, t: f64) -> Vec2 {
        self.d_ext + self.d_int.at(t)
    }

    fn derivative(&self, k: &Coefficients, u: &Vec2, d: &Vec2, s: &PlantState) -> PlantState {
        PlantState {
            x: s.dx,
            dx: k.acceleration(&s.x, &s.dx, u, d),
        }
    }
}

fn axpy(s: &PlantState, h: f64, k: &PlantState) -> PlantState {
    PlantState {
        x: s.x + k.x * h,
        dx: s.dx + k.dx * h,
    }
}

/// Integration method. RK4 is the default: at h = 1 ms it is accurate to ~1e-13 rad (see
/// BENCHMARKS.md); Euler and Heun exist for the accuracy-per-cost table and for teaching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    Euler,
    Heun,
    Rk4,
}

impl Method {
    pub fn from_index(i: i32) -> Option<Self> {
        match i {
            1 => Some(Self::Euler),
            2 => Some(Self::Heun),
            3 => Some(Self::Rk4),
            _ => None,
        }
    }
}

/// One substep; `u(offset)` is the torque-making voltage at `t + offset` (constant for the
/// paper's actuator, time-varying through a motor lag).
fn step_once(
    method: Method,
    inp: &StepInputs,
    k: &Coefficients,
    t: f64,
    s: &PlantState,
    h: f64,
    u: impl Fn(f64) -> Vec2,
) -> PlantState {
    match method {
        Method::Euler => axpy(s, h, &inp.derivative(k, &u(0.0), &inp.d(t), s)),
        Method::Heun => {
            let k1 = inp.derivative(k, &u(0.0), &inp.d(t), s);
            let k2 = inp.derivative(k, &u(h), &inp.d(t + h), &axpy(s, h, &k1));
            PlantState {
                x: s.x + (k1.x + k2.x) * (0.5 * h),
                dx: s.dx + (k1.dx + k2.dx) * (0.5 * h),
            }
        }
        Method::Rk4 => {
            // The two middle stages share their time: three disturbance evaluations, not four;
            // without the sine, one (the same bits `d` gives at every time).
            let (d_start, d_mid, d_end) = if inp.d_int.is_zero() {
                let d = inp.d_ext + Vec2::zeros();
                (d, d, d)
            } else {
                (inp.d(t), inp.d(t + 0.5 * h), inp.d(t + h))
            };
            let u_mid = u(0.5 * h);
            let k1 = inp.derivative(k, &u(0.0), &d_start, s);
            let k2 = inp.derivative(k, &u_mid, &d_mid, &axpy(s, 0.5 * h, &k1));
            let k3 = inp.derivative(k, &u_mid, &d_mid, &axpy(s, 0.5 * h, &k2));
            let k4 = inp.derivative(k, &u(h), &d_end, &axpy(s, h, &k3));
            let w = h / 6.0;
            PlantState {
                x: s.x + (k1.x + (k2.x + k3.x) * 2.0 + k4.x) * w,
                dx: s.dx + (k1.dx + (k2.dx + k3.dx) * 2.0 + k4.dx) * w,
            }
        }
    }
}

/// Number of equal substeps so that none exceeds `h_max` by more than [`SUBSTEP_SLACK`]
/// (relative), at least one.
pub fn substeps(h: f64, h_max: f64) -> u64 {
    // The usual case, without the ceil (a library call on x86-64 without SSE4.1): it is 1.
    if h > 0.0 && h <= h_max * (1.0 + SUBSTEP_SLACK) {
        return 1;
    }
    let n = (h / h_max * (1.0 - SUBSTEP_SLACK)).ceil();
    if n.is_finite() && n >= 1.0 {
        n as u64
    } else {
        1
    }
}

/// How much longer than `h_max` a substep may be. A host's step is the difference of two
/// times, `t[k+1] - t[k]`, so it carries the rounding of `t`: at t = 10 s a 1 ms step is off by
/// up to 2e-12 relative, at 1e5 s by 2e-8. A tighter slack (it was 1e-12) split every such
/// step into two substeps, so the cost of a step, and its result in the last bits, depended on
/// when it was taken (6 % of the steps of a 10 s run at 1 ms, 55 % between 10 s and 30 s).
pub const SUBSTEP_SLACK: f64 = 1e-6;

/// Advance `s` from `t` to `t + h` in equal substeps no longer than `h_max`.
pub fn advance(
    method: Method,
    inp: &StepInputs,
    t: f64,
    s: &PlantState,
    h: f64,
    h_max: f64,
) -> PlantState {
    let n = substeps(h, h_max);
    let dt = h / n as f64;
    let k = inp.coef;
    let mut state = *s;
    for i in 0..n {
        state = step_once(method, inp, k, t + i as f64 * dt, &state, dt, |_| inp.u);
    }
    state
}

/// [`advance`] through a real actuator and the pitch stop: `inp.u` is the amplifier's output,
/// `w` the motor lag state at `t`; returns the state and the lag state at `t + h`, and how many
/// substeps ended on a stop. The lag is
/// solved exactly under the held voltage at every stage; the stop acts after each substep.
#[allow(clippy::too_many_arguments)]
pub fn advance_rig(
    method: Method,
    inp: &StepInputs,
    act: &Actuator,
    stop: &PitchStop,
    t: f64,
    s: &PlantState,
    w: &Vec2,
    h: f64,
    h_max: f64,
) -> (PlantState, Vec2, u32) {
    let n = substeps(h, h_max);
    let dt = h / n as f64;
    let k = inp.coef;
    let mut state = *s;
    let mut lag = *w;
    let mut hits = 0;
    // The stages sit at 0, dt/2 and dt into each substep: two decay factors serve them all.
    let (half, full) = (act.decay(0.5 * dt), act.decay(dt));
    for i in 0..n {
        let w0 = lag;
        let thrust = |offset: f64| {
            if offset == 0.0 {
                return act.thrust(&w0, &inp.u);
            }
            let w = if offset == dt {
                Actuator::lagged_by(&w0, &inp.u, &full)
            } else if offset == 0.5 * dt {
                Actuator::lagged_by(&w0, &inp.u, &half)
            } else {
                act.lagged(&w0, &inp.u, offset)
            };
            act.effective(&w)
        };
        state = step_once(method, inp, k, t + i as f64 * dt, &state, dt, thrust);
        lag = Actuator::lagged_by(&w0, &inp.u, &full);
        if stop.apply(&mut state) {
            hits += 1;
        }
    }
    (state, lag, hits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::PlantParams;

    fn run(method: Method, h: f64, t_end: f64) -> PlantState {
        let p = PlantParams::NOMINAL;
        let dist = SineDisturbance {
            amp: Vec2::new(0.75, 0.75),
            omega: 2.5,
        };
        let mut s = PlantState::default();
        let steps = (t_end / 0.01).round() as usize;
        for k in 0..steps {
            let t = k as f64 * 0.01;
            // Piecewise-constant voltages, as a controller would send them.
            let u = Vec2::new(0.3 + 0.2 * (3.0 * t).sin(), 3.1 + 0.5 * (2.0 * t).cos());
            let inp = StepInputs {
                coef: &Coefficients::of(&p),
                u,
                d_ext: Vec2::zeros(),
                d_int: &dist,
            };
            s = advance(method, &inp, t, &s, 0.01, h);
        }
        s
    }

    fn err(a: &PlantState, b: &PlantState) -> f64 {
        (a.x - b.x).abs().max().max((a.dx - b.dx).abs().max())
    }

    #[test]
    fn convergence_orders() {
        let reference = run(Method::Rk4, 1e-5, 2.0);
        for (method, order) in [
            (Method::Euler, 1.0),
            (Method::Heun, 2.0),
            (Method::Rk4, 4.0),
        ] {
            let e1 = err(&run(method, 1e-2, 2.0), &reference);
            let e2 = err(&run(method, 5e-3, 2.0), &reference);
            let observed = (e1 / e2).log2();
            assert!(
                (observed - order).abs() < 0.3,
                "{method:?}: observed order {observed}, errors {e1:e} {e2:e}"
            );
        }
    }

    #[test]
    fn rk4_at_default_step_is_far_below_control_effects() {
        let reference = run(Method::Rk4, 1e-5, 10.0);
        let e = err(&run(Method::Rk4, 1e-3, 10.0), &reference);
        assert!(e < 1e-8, "RK4 at 1 ms: state error {e:e}");
    }

    #[test]
    fn the_rig_path_with_an_ideal_actuator_is_the_paper_path_bit_for_bit() {
        let p = PlantParams::NOMINAL;
        let dist = SineDisturbance {
            amp: Vec2::new(0.75, 0.75),
            omega: 2.5,
        };
        let inp = StepInputs {
            coef: &Coefficients::of(&p),
            u: Vec2::new(0.8, 3.3),
            d_ext: Vec2::new(0.01, -0.02),
            d_int: &dist,
        };
        let s = PlantState {
            x: Vec2::new(0.1, 0.2),
            dx: Vec2::new(-0.3, 0.4),
        };
        for method in [Method::Euler, Method::Heun, Method::Rk4] {
            let a = advance(method, &inp, 0.3, &s, 1e-3, 4e-4);
            let (b, _, hits) = advance_rig(
                method,
                &inp,
                &Actuator::IDEAL,
                &PitchStop::OFF,
                0.3,
                &s,
                &Vec2::zeros(),
                1e-3,
                4e-4,
            );
            assert_eq!(a, b);
            assert_eq!(hits, 0);
        }
    }

    #[test]
    fn rk4_through_a_motor_lag_keeps_fourth_order() {
        let p = PlantParams::NOMINAL;
        let dist = SineDisturbance::default();
        let act = Actuator {
            tau: Vec2::new(0.02, 0.05),
            dead_band: Vec2::new(0.0, 0.0),
            ..Actuator::IDEAL
        };
        let run = |h: f64| {
            let mut s = PlantState::default();
            let mut w = Vec2::zeros();
            for k in 0..100 {
                let t = k as f64 * 0.01;
                let inp = StepInputs {
                    coef: &Coefficients::of(&p),
                    u: Vec2::new(0.3 + 0.2 * (3.0 * t).sin(), 3.1 + 0.5 * (2.0 * t).cos()),
                    d_ext: Vec2::zeros(),
                    d_int: &dist,
                };
                (s, w, _) =
                    advance_rig(Method::Rk4, &inp, &act, &PitchStop::OFF, t, &s, &w, 0.01, h);
            }
            (s, w)
        };
        let (reference, w_ref) = run(1e-5);
        let (e1, w1) = run(1e-2);
        let (e2, _) = run(5e-3);
        let order = (err(&e1, &reference) / err(&e2, &reference)).log2();
        assert!((order - 4.0).abs() < 0.3, "observed order {order}");
        // The lag state itself is exact at every step, whatever the substep.
        assert!((w1 - w_ref).abs().max() < 1e-12);
    }

    #[test]
    fn substep_count() {
        assert_eq!(substeps(1e-3, 1e-3), 1);
        assert_eq!(substeps(1e-3, 4e-4), 3);
        assert_eq!(substeps(0.3 * 3.0 / 0.9, 1.0), 1);
        assert_eq!(substeps(1.0, 0.0), 1);
        assert_eq!(substeps(2e-3 * (1.0 + 1e-9), 1e-3), 2);
        assert_eq!(substeps(1e-3 * (1.0 + 1e-5), 1e-3), 2);
    }

    #[test]
    fn a_step_off_only_by_the_rounding_of_time_is_one_substep() {
        // The steps a host takes on a grid k * h, over a day of simulated time.
        let h = 1e-3;
        for k in (0..86_400_000u64).step_by(7919) {
            let (a, b) = (k as f64 * h, (k + 1) as f64 * h);
            assert_eq!(substeps(b - a, h), 1, "step at t = {a}: {}", b - a);
            assert_eq!(substeps(b - a, h / 4.0), 4, "step at t = {a}: {}", b - a);
        }
    }
}
