//! `Heli2DofPlant`: eq. (1). In Co-Simulation it is integrated inside fmi2DoStep with the
//! inputs held over the step; in Model Exchange the host integrates the states from the
//! derivatives computed here.
//!
//! The rig effects (`heli::rig`) sit around eq. (1): amplifier limits per axis and the motor lag
//! and dead band between the voltage inputs and the torque, the encoders and the measurement
//! noise between the states and the `*_meas` outputs, and the pitch stops on the state. The
//! sensors live here, beside the true states, because they are hardware of the rig: a
//! controller of any kind (ours or a user's) then sees what a real one would, and the true
//! states stay outputs for judging the result.
#![deny(unsafe_code)]

use fmi_export::{Ctx, FmuModel, Jacobian, Log, Values};
use heli::integrator::{advance, advance_rig, Method, PlantState, SineDisturbance, StepInputs};
use heli::plant::{Coefficients, PlantParams};
use heli::rig::{Actuator, Encoder, Noise, PitchStop};
use heli::{at, Vec2};
use serde::{Deserialize, Serialize};

pub mod md {
    include!(concat!(env!("OUT_DIR"), "/model_description.rs"));
}
use md::vr;

/// Parameters, read at initialization (fixed ones) and whenever a tunable one is set, so that
/// a step reads no parameter from the value table.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Plant {
    params: PlantParams,
    /// eq. (1)'s coefficients of `params`, for the Model Exchange right-hand side.
    coef: Coefficients,
    method: Method,
    h_max: f64,
    act: Actuator,
    dist: SineDisturbance,
    stop: PitchStop,
    encoder: Encoder,
    /// The generator and the sample of the current communication point: part of the FMU state,
    /// so that a restored run draws the same numbers.
    noise: Noise,
    stop_hits: i32,
}

fn actuator(v: &Values) -> Actuator {
    Actuator {
        v_max: Vec2::new(v.r(vr::VP_MAX), v.r(vr::VY_MAX)),
        tau: Vec2::new(v.r(vr::TAU_P), v.r(vr::TAU_Y)),
        dead_band: Vec2::new(v.r(vr::DEAD_BAND_P), v.r(vr::DEAD_BAND_Y)),
    }
}

fn pitch_stop(v: &Values) -> PitchStop {
    PitchStop {
        enabled: v.b(vr::PITCH_STOP),
        min: v.r(vr::THETA_MIN),
        max: v.r(vr::THETA_MAX),
        restitution: v.r(vr::RESTITUTION),
    }
}

fn noise_std(v: &Values) -> [f64; 4] {
    [
        v.r(vr::NOISE_THETA),
        v.r(vr::NOISE_PSI),
        v.r(vr::NOISE_DTHETA),
        v.r(vr::NOISE_DPSI),
    ]
}

fn lag_state(v: &Values) -> Vec2 {
    let [p, y] = v.block::<2>(vr::VP_LAG);
    Vec2::new(p, y)
}

fn disturbance(v: &Values) -> SineDisturbance {
    SineDisturbance {
        amp: Vec2::new(v.r(vr::D_AMP_THETA), v.r(vr::D_AMP_PSI)),
        omega: v.r(vr::D_OMEGA),
    }
}

fn params(v: &Values) -> PlantParams {
    PlantParams {
        m: v.r(vr::M),
        g: v.r(vr::G),
        l: v.r(vr::L),
        jp: v.r(vr::JP),
        dp: v.r(vr::DP),
        jy: v.r(vr::JY),
        dy: v.r(vr::DY),
        kpp: v.r(vr::KPP),
        kpy: v.r(vr::KPY),
        kyp: v.r(vr::KYP),
        kyy: v.r(vr::KYY),
    }
}

fn state(v: &Values) -> PlantState {
    let [theta, psi, dtheta, dpsi] = v.block::<4>(STEP_BLOCK);
    PlantState {
        x: Vec2::new(theta, psi),
        dx: Vec2::new(dtheta, dpsi),
    }
}

fn initial_state(v: &Values) -> PlantState {
    PlantState {
        x: Vec2::new(v.r(vr::THETA0), v.r(vr::PSI0)),
        dx: Vec2::new(v.r(vr::DTHETA0), v.r(vr::DPSI0)),
    }
}

/// The motors' lag states at the start: `Vp_lag0`, `Vy_lag0` (a run that starts mid-flight, as
/// an identification window does), 0 on an axis without lag, whose state is unused.
fn write_lag0(v: &mut Values, act: &Actuator) {
    for (tau, state, start) in [
        (act.tau.x, vr::VP_LAG, vr::VP_LAG0),
        (act.tau.y, vr::VY_LAG, vr::VY_LAG0),
    ] {
        let w0 = if tau > 0.0 { v.r(start) } else { 0.0 };
        v.set_r(state, w0);
    }
}

fn write_state(v: &mut Values, s: &PlantState) {
    v.set_block(STEP_BLOCK, [s.x.x, s.x.y, s.dx.x, s.dx.y]);
}

/// The states, the voltage inputs and the external disturbance inputs, in one read of the
/// eight consecutive references from `STEP_BLOCK`.
fn state_and_inputs(v: &Values) -> (PlantState, Vec2, Vec2) {
    let [theta, psi, dtheta, dpsi, vp, vy, d_theta, d_psi] = v.block::<8>(STEP_BLOCK);
    let s = PlantState {
        x: Vec2::new(theta, psi),
        dx: Vec2::new(dtheta, dpsi),
    };
    (s, Vec2::new(vp, vy), Vec2::new(d_theta, d_psi))
}

/// The first of the states theta, psi, dtheta, dpsi and the inputs Vp, Vy, d_theta, d_psi,
/// which the step reads as one block (and the lag states after it, as another).
const STEP_BLOCK: u32 = vr::THETA;
const _: () = assert!(
    vr::PSI == STEP_BLOCK + 1
        && vr::DTHETA == STEP_BLOCK + 2
        && vr::DPSI == STEP_BLOCK + 3
        && vr::VP == STEP_BLOCK + 4
        && vr::VY == STEP_BLOCK + 5
        && vr::D_THETA == STEP_BLOCK + 6
        && vr::D_PSI == STEP_BLOCK + 7
        && vr::VY_LAG == vr::VP_LAG + 1
        && vr::VY_APPLIED == vr::VP_APPLIED + 1
        && vr::VY_THRUST == vr::VP_THRUST + 1
        && vr::PSI_MEAS == vr::THETA_MEAS + 1
        && vr::DTHETA_MEAS == vr::THETA_MEAS + 2
        && vr::DPSI_MEAS == vr::THETA_MEAS + 3
);

fn finite(w: &Vec2) -> bool {
    w.x.is_finite() && w.y.is_finite()
}

fn applied_voltages(v: &Values, act: &Actuator) -> Vec2 {
    let [vp, vy] = v.block::<2>(vr::VP);
    act.clamped(&Vec2::new(vp, vy))
}

impl Plant {
    /// Eq. (1)'s accelerations and the motor lag rates at the current values, computed from the
    /// inputs (not from the outputs `calculate` stores), so that `calculate_derived` and the
    /// direct right-hand side `derivatives` give the same bits and need no `calculate` first.
    fn rates(&self, v: &Values, ctx: Ctx) -> Result<(Vec2, Vec2), String> {
        // In initialization mode parameters may still change: read them, not the cache (which
        // is borrowed, not copied: this runs at every evaluation of the right-hand side).
        let fresh;
        let (coef, dist, act) = if ctx.initializing {
            fresh = (Coefficients::of(&params(v)), disturbance(v), actuator(v));
            (&fresh.0, &fresh.1, &fresh.2)
        } else {
            (&self.coef, &self.dist, &self.act)
        };
        let (s, u_raw, d_ext) = state_and_inputs(v);
        let w = lag_state(v);
        let u_amp = act.clamped(&u_raw);
        let u = act.thrust(&w, &u_amp);
        let d = d_ext + dist.at(ctx.time);
        let a = coef.acceleration(&s.x, &s.dx, &u, &d);
        if !finite(&a) {
            return Err(format!(
                "eq. (1) gives a non-finite acceleration at t = {} (state {s:?}, voltages {u:?}, disturbance {d:?})",
                ctx.time
            ));
        }
        let dw = act.lag_rate(&w, &u_amp);
        if !finite(&dw) {
            return Err(format!(
                "the motor lag rates are not finite at t = {} (lag states {w:?}, voltages {u_amp:?})",
                ctx.time
            ));
        }
        Ok((a, dw))
    }

    /// What the sensors report for the current state: encoder readings and noise.
    fn write_measurements(&self, v: &mut Values) {
        let s = state(v);
        let x = self.encoder.read(&s.x);
        let mut m = [x.x, x.y, s.dx.x, s.dx.y];
        // Without noise the readings are the states themselves, to the bit (even -0.0).
        if !self.noise.is_off() {
            for (m, n) in m.iter_mut().zip(self.noise.current) {
                *m += n;
            }
        }
        v.set_block(vr::THETA_MEAS, m);
    }
}

const UNKNOWNS: &[u32] = &[
    vr::THETA,
    vr::PSI,
    vr::DTHETA,
    vr::DPSI,
    vr::DDTHETA,
    vr::DDPSI,
    vr::DER_VP_LAG,
    vr::DER_VY_LAG,
    vr::THETA_MEAS,
    vr::PSI_MEAS,
    vr::DTHETA_MEAS,
    vr::DPSI_MEAS,
];
const KNOWNS: &[u32] = &[
    vr::VP,
    vr::VY,
    vr::D_THETA,
    vr::D_PSI,
    vr::THETA,
    vr::PSI,
    vr::DTHETA,
    vr::DPSI,
    vr::VP_LAG,
    vr::VY_LAG,
];

impl FmuModel for Plant {
    const MODEL_IDENTIFIER: &'static str = md::MODEL_IDENTIFIER;
    const GUID: &'static str = md::GUID;
    const VARIABLES: &'static [fmi_export::VarInfo] = md::VARIABLES;
    const LOG_CATEGORIES: &'static [&'static str] = md::LOG_CATEGORIES;
    const INSTANTIATION_TOKEN: &'static str = md::INSTANTIATION_TOKEN;
    const VARIABLES3: &'static [fmi_export::Var3] = md::VARIABLES3;
    const TIME_VR3: u32 = md::TIME_VR3;
    const DEPENDENCIES3: &'static [fmi_export::Dependency3] = md::DEPENDENCIES3;

    fn new() -> Self {
        Self {
            params: PlantParams::NOMINAL,
            coef: Coefficients::of(&PlantParams::NOMINAL),
            method: Method::Rk4,
            h_max: 1e-3,
            act: Actuator::IDEAL,
            dist: SineDisturbance::default(),
            stop: PitchStop::OFF,
            encoder: Encoder::EXACT,
            noise: Noise::new([0.0; 4], 1),
            stop_hits: 0,
        }
    }

    fn update_parameters(&mut self, v: &Values) -> Result<(), String> {
        // Only the amplifier limits and the disturbance are tunable.
        self.act.v_max = Vec2::new(v.r(vr::VP_MAX), v.r(vr::VY_MAX));
        self.dist = disturbance(v);
        Ok(())
    }

    fn initialize(&mut self, v: &mut Values, _t0: f64, log: &mut Log) -> Result<(), String> {
        let p = params(v);
        p.validate()?;
        let method =
            Method::from_index(v.i(vr::INTEGRATOR)).ok_or("integrator must be 1, 2 or 3")?;
        let s0 = initial_state(v);
        if ![s0.x, s0.dx]
            .iter()
            .all(|w| w.iter().all(|x| x.is_finite()))
        {
            return Err("initial state is not finite".into());
        }
        let lag0 = [v.r(vr::VP_LAG0), v.r(vr::VY_LAG0)];
        if !lag0.iter().all(|w| w.is_finite()) {
            return Err(format!(
                "Vp_lag0, Vy_lag0 = {lag0:?}: the motors' initial lag states must be finite"
            ));
        }
        let act = actuator(v);
        act.validate()?;
        let stop = pitch_stop(v);
        stop.validate()?;
        if !stop.contains(s0.x.x) {
            return Err(format!(
                "theta0 = {} rad lies outside the pitch stops [theta_min, theta_max] = [{}, {}]",
                s0.x.x, stop.min, stop.max
            ));
        }
        let encoder = Encoder {
            counts: [v.i(vr::COUNTS_THETA), v.i(vr::COUNTS_PSI)],
            origin: s0.x,
        };
        encoder.validate()?;
        let std = noise_std(v);
        Noise::validate(&std)?;
        let seed = v.i(vr::SEED);
        let seed = u64::try_from(seed).map_err(|_| format!("seed = {seed} must be >= 0"))?;
        let mut noise = Noise::new(std, seed);
        if !noise.is_off() {
            // The sample of the first communication point.
            noise.draw();
        }
        *self = Self {
            params: p,
            coef: Coefficients::of(&p),
            method,
            h_max: v.r(vr::H_MAX),
            act,
            dist: disturbance(v),
            stop,
            encoder,
            noise,
            stop_hits: 0,
        };
        write_state(v, &s0);
        write_lag0(v, &self.act);
        v.set_i(vr::STOP_HITS, 0);
        log.event(format!(
            "initialized: {method:?}, h_max = {} s, parameters {p:?}; rig: {act:?}, {stop:?}, encoder counts {:?}, noise std {std:?} (seed {seed})",
            self.h_max, encoder.counts
        ));
        Ok(())
    }

    fn model_exchange_supported(&self, _v: &Values) -> Result<(), String> {
        if !self.noise.is_off() {
            return Err("measurement noise (noise_*) is not available in Model Exchange: a sampled noise has no continuous-time derivative, and a variable-step solver would integrate whatever sample it last saw. Use the Co-Simulation interface, which draws one sample per communication step".into());
        }
        if self.stop.enabled {
            return Err("pitch_stop is not available in Model Exchange: the impact resets the state inside the integrator step. Use the Co-Simulation interface".into());
        }
        Ok(())
    }

    const STATES: &'static [u32] = md::STATES;
    const DERIVATIVES: &'static [u32] = md::DERIVATIVES;
    const EVENT_INDICATORS: usize = md::EVENT_INDICATORS;

    fn calculate(&mut self, v: &mut Values, ctx: Ctx, _log: &mut Log) -> Result<(), String> {
        let fresh;
        let act = if ctx.initializing {
            write_state(v, &initial_state(v));
            fresh = actuator(v);
            write_lag0(v, &fresh);
            &fresh
        } else {
            &self.act
        };
        let u = applied_voltages(v, act);
        if !act.has_dynamics() && self.encoder.is_exact() && self.noise.is_off() {
            // The paper's plant: the thrust is the applied voltage and the readings are the
            // states, to the bit, without computing them.
            let s = v.block::<4>(STEP_BLOCK);
            v.set_block(vr::VP_APPLIED, [u.x, u.y]);
            v.set_block(vr::VP_THRUST, [u.x, u.y]);
            v.set_block(vr::THETA_MEAS, s);
            return Ok(());
        }
        let thrust = act.thrust(&lag_state(v), &u);
        v.set_block(vr::VP_APPLIED, [u.x, u.y]);
        v.set_block(vr::VP_THRUST, [thrust.x, thrust.y]);
        self.write_measurements(v);
        Ok(())
    }

    fn calculate_derived(&mut self, v: &mut Values, ctx: Ctx) -> Result<(), String> {
        let (a, dw) = self.rates(v, ctx)?;
        v.set_r(vr::DDTHETA, a.x);
        v.set_r(vr::DDPSI, a.y);
        v.set_r(vr::DER_VP_LAG, dw.x);
        v.set_r(vr::DER_VY_LAG, dw.y);
        Ok(())
    }

    const DIRECT_DERIVATIVES: bool = true;

    fn derivatives(&self, v: &Values, ctx: Ctx, dx: &mut [f64]) -> Result<(), String> {
        let (a, dw) = self.rates(v, ctx)?;
        let [_, _, dtheta, dpsi] = v.block::<4>(STEP_BLOCK);
        if let Some(dx) = dx.get_mut(..6) {
            dx.copy_from_slice(&[dtheta, dpsi, a.x, a.y, dw.x, dw.y]);
        }
        Ok(())
    }

    fn jacobian(&self, v: &Values, _ctx: Ctx) -> Result<Jacobian, String> {
        let s = state(v);
        let act = &self.act;
        let raw = Vec2::new(v.r(vr::VP), v.r(vr::VY));
        let u = applied_voltages(v, act);
        let w = lag_state(v);
        let thrust = act.thrust(&w, &u);
        let j = self.coef.acceleration_jacobian(&s.x, &s.dx, &thrust);
        // d thrust_k / d (its source): the dead band's slope at the source.
        let source = Vec2::new(
            if act.tau.x > 0.0 { w.x } else { u.x },
            if act.tau.y > 0.0 { w.y } else { u.y },
        );
        let slope = act.effective_slope(&source);
        let unclamped = |k: usize| {
            raw.get(k)
                .map_or(false, |r| r.abs() <= at(&act.v_max, k, 0))
        };
        let n = KNOWNS.len();
        let mut data = vec![0.0; UNKNOWNS.len() * n];
        let mut put = |row: usize, col: usize, x: f64| {
            if let Some(d) = data.get_mut(row * n + col) {
                *d = x;
            }
        };
        // Outputs are the states themselves; der(theta) = dtheta, der(psi) = dpsi.
        for i in 0..4 {
            put(i, 4 + i, 1.0);
        }
        let tau = [act.tau.x, act.tau.y];
        let slope = [slope.x, slope.y];
        for i in 0..2 {
            let row = 4 + i;
            // The torque comes from the voltage inputs (flat where the amplifier clamps them) or,
            // through a lag, from the lag state; either way through the dead band's slope.
            for (k, (tau_k, slope_k)) in tau.iter().zip(slope.iter()).enumerate() {
                let du = at(&j.u, i, k) * slope_k;
                if *tau_k > 0.0 {
                    put(row, 8 + k, du);
                } else if unclamped(k) {
                    put(row, k, du);
                }
            }
            put(row, 2 + i, 1.0);
            put(row, 4, at(&j.state, i, 0));
            put(row, 6, at(&j.state, i, 1));
            put(row, 7, at(&j.state, i, 2));
        }
        for (k, tau_k) in tau.iter().enumerate() {
            if *tau_k > 0.0 {
                if unclamped(k) {
                    put(6 + k, k, 1.0 / tau_k);
                }
                put(6 + k, 8 + k, -1.0 / tau_k);
            }
        }
        // The measured outputs: an exact angle follows the state one to one, an encoder reading
        // is flat between counts; a rate is the state plus noise.
        let q = self.encoder.resolution();
        for (k, qk) in [q.x, q.y].iter().enumerate() {
            if *qk == 0.0 {
                put(8 + k, 4 + k, 1.0);
            }
            put(10 + k, 6 + k, 1.0);
        }
        Ok(Jacobian {
            unknowns: UNKNOWNS,
            knowns: KNOWNS,
            data,
        })
    }

    // The step needs only the amplifier's output, computed here from the inputs: the outputs
    // `calculate` writes would be overwritten unread.
    const STEP_USES_CALCULATE: bool = false;

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, _log: &mut Log) -> Result<(), String> {
        let (s, u_raw, d_ext) = state_and_inputs(v);
        let inputs = StepInputs {
            coef: &self.coef,
            u: self.act.clamped(&u_raw),
            d_ext,
            d_int: &self.dist,
        };
        // The paper's plant takes the path it always took; the rig's only when it is asked for
        // (without it the lag states stay as they are: the thrust is the clamped voltage).
        let (next, lag, hits) = if self.act.has_dynamics() || self.stop.enabled {
            let w = lag_state(v);
            let (next, lag, hits) = advance_rig(
                self.method,
                &inputs,
                &self.act,
                &self.stop,
                t,
                &s,
                &w,
                h,
                self.h_max,
            );
            (next, Some(lag), hits)
        } else {
            (advance(self.method, &inputs, t, &s, h, self.h_max), None, 0)
        };
        if !(finite(&next.x) && finite(&next.dx) && lag.as_ref().map_or(true, finite)) {
            return Err(format!(
                "the plant state became non-finite (inputs {inputs:?}); state kept at t = {t}"
            ));
        }
        write_state(v, &next);
        if let Some(lag) = lag {
            v.set_block(vr::VP_LAG, [lag.x, lag.y]);
        }
        if hits > 0 {
            self.stop_hits = self
                .stop_hits
                .saturating_add(i32::try_from(hits).unwrap_or(i32::MAX));
            v.set_i(vr::STOP_HITS, self.stop_hits);
        }
        if !self.noise.is_off() {
            self.noise.draw();
        }
        Ok(())
    }
}

fmi_export::export_fmu!(Plant);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generated_table_is_consistent() {
        assert_eq!(
            fmi_export::vars::table_errors(md::VARIABLES),
            Vec::<String>::new()
        );
    }

    #[test]
    fn layer_categories_are_declared() {
        for c in [
            "logEvents",
            "logStatusWarning",
            "logStatusError",
            "logStatusFatal",
            "logFmiCalls",
        ] {
            assert!(md::LOG_CATEGORIES.contains(&c), "{c}");
        }
    }

    /// A model at its start values with `params` set, after initialization mode.
    fn initialized(params: &[(u32, f64)]) -> (Plant, Values) {
        let mut v = Values::from_start(md::VARIABLES);
        for (r, x) in params {
            v.set_r(*r, *x);
        }
        let mut p = Plant::new();
        let ctx = Ctx {
            time: 0.0,
            initializing: true,
            interface: fmi_export::Interface::ModelExchange,
        };
        p.calculate(&mut v, ctx, &mut Log::default()).unwrap();
        p.initialize(&mut v, 0.0, &mut Log::default()).unwrap();
        p.update_parameters(&v).unwrap();
        (p, v)
    }

    /// A model after `initialize` with every rig effect and the disturbance on (lag, dead band,
    /// a 12-V yaw amplifier, a sine disturbance), at a state away from hover.
    fn rig_model(theta: f64, dpsi: f64, vp: f64, vy: f64) -> (Plant, Values) {
        let (p, mut v) = initialized(&[
            (vr::TAU_P, 0.03),
            (vr::TAU_Y, 0.04),
            (vr::DEAD_BAND_P, 0.1),
            (vr::DEAD_BAND_Y, 0.2),
            (vr::VY_MAX, 12.0),
            (vr::D_AMP_THETA, 0.3),
            (vr::D_AMP_PSI, 0.2),
        ]);
        for (r, x) in [
            (vr::THETA, theta),
            (vr::DPSI, dpsi),
            (vr::DTHETA, -0.2),
            (vr::VP_LAG, 0.5 * vp),
            (vr::VY_LAG, 0.9 * vy),
            (vr::VP, vp),
            (vr::VY, vy),
        ] {
            v.set_r(r, x);
        }
        (p, v)
    }

    #[test]
    fn the_direct_right_hand_side_gives_the_bits_of_calculate_and_calculate_derived() {
        for (k, (theta, dpsi, vp, vy)) in [
            (0.3, 0.7, 2.0, 30.0),
            (-1.1, -0.4, -5.0, 0.05),
            (0.0, 0.0, 0.0, 0.0),
        ]
        .into_iter()
        .enumerate()
        {
            let (mut p, mut v) = rig_model(theta, dpsi, vp, vy);
            let ctx = Ctx {
                time: 0.37 * k as f64,
                initializing: false,
                interface: fmi_export::Interface::ModelExchange,
            };
            let mut direct = [f64::NAN; 6];
            p.derivatives(&v, ctx, &mut direct).unwrap();
            let untouched = v.clone();
            p.calculate(&mut v, ctx, &mut Log::default()).unwrap();
            p.calculate_derived(&mut v, ctx).unwrap();
            let stored: Vec<f64> = Plant::DERIVATIVES.iter().map(|r| v.r(*r)).collect();
            assert_eq!(
                direct.map(f64::to_bits).to_vec(),
                stored.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            assert_ne!(
                untouched, v,
                "calculate stores outputs; derivatives must not"
            );
        }
    }

    #[test]
    fn a_step_without_calculate_first_is_the_step_after_it() {
        for rig in [false, true] {
            let (mut a, mut va) = if rig {
                rig_model(0.3, 0.7, 2.0, 30.0)
            } else {
                // Inputs set after initialization, as a host sets them between steps.
                let (p, mut v) = initialized(&[]);
                v.set_r(vr::VP, 3.0);
                v.set_r(vr::VY, -30.0);
                (p, v)
            };
            let (mut b, mut vb) = (a.clone(), va.clone());
            let ctx = Ctx {
                time: 0.0,
                initializing: false,
                interface: fmi_export::Interface::CoSimulation,
            };
            b.calculate(&mut vb, ctx, &mut Log::default()).unwrap();
            for _ in 0..3 {
                a.do_step(&mut va, 0.0, 1e-3, &mut Log::default()).unwrap();
                b.do_step(&mut vb, 0.0, 1e-3, &mut Log::default()).unwrap();
            }
            for r in [
                vr::THETA,
                vr::PSI,
                vr::DTHETA,
                vr::DPSI,
                vr::VP_LAG,
                vr::VY_LAG,
            ] {
                assert_eq!(va.r(r).to_bits(), vb.r(r).to_bits(), "rig {rig}, vr {r}");
            }
        }
    }

    #[test]
    fn the_motors_start_from_their_given_lag_states_and_an_axis_without_lag_ignores_it() {
        // Pitch with a lag started at its held input stays there; yaw has no lag, so its
        // Vy_lag0 is ignored and its state stays the unused 0.
        let (mut p, mut v) =
            initialized(&[(vr::TAU_P, 0.02), (vr::VP_LAG0, 5.0), (vr::VY_LAG0, 3.0)]);
        assert_eq!((v.r(vr::VP_LAG), v.r(vr::VY_LAG)), (5.0, 0.0));
        v.set_r(vr::VP, 5.0);
        p.do_step(&mut v, 0.0, 1e-3, &mut Log::default()).unwrap();
        assert!((v.r(vr::VP_LAG) - 5.0).abs() < 1e-12, "{}", v.r(vr::VP_LAG));
        assert_eq!(v.r(vr::VY_LAG), 0.0);
        // At rest by default: the same input makes the state rise from 0.
        let (mut q, mut w) = initialized(&[(vr::TAU_P, 0.02)]);
        w.set_r(vr::VP, 5.0);
        q.do_step(&mut w, 0.0, 1e-3, &mut Log::default()).unwrap();
        let rest = 5.0 * (1.0 - (-1e-3_f64 / 0.02).exp());
        assert!((w.r(vr::VP_LAG) - rest).abs() < 1e-9, "{}", w.r(vr::VP_LAG));
    }

    #[test]
    fn a_lag_state_that_is_not_finite_is_refused_at_initialization() {
        let mut v = Values::from_start(md::VARIABLES);
        v.set_r(vr::VP_LAG0, f64::NAN);
        let err = Plant::new()
            .initialize(&mut v, 0.0, &mut Log::default())
            .unwrap_err();
        assert!(err.contains("Vp_lag0"), "{err}");
    }

    #[test]
    fn start_values_are_the_papers_nominal_parameters() {
        let v = Values::from_start(md::VARIABLES);
        assert_eq!(params(&v), PlantParams::NOMINAL);
        assert_eq!(v.r(vr::VP_MAX), 24.0);
        assert_eq!(v.r(vr::VY_MAX), 24.0);
        assert_eq!(v.r(vr::D_OMEGA), 2.5);
        assert_eq!(v.i(vr::INTEGRATOR), 3);
    }
}
