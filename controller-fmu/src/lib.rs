//! `Heli2DofController`: SRASMC (eq. 11) or conventional SMC (eq. 4).
//!
//! The output is a direct function of the inputs. In Co-Simulation the inputs and the output are
//! held over a step and the adaptation law is integrated exactly under that hold. In Model
//! Exchange the estimates are continuous states integrated by the host; the rules that refuse or
//! freeze an update in Co-Simulation become modes switched at state events
//! (`heli::continuous`), and the reference's corners are time events.
#![deny(unsafe_code)]

mod timing;

use fmi_export::{Ctx, EventUpdate, FmuModel, Interface, Jacobian, Log, Values};
use heli::compensation::{self as comp, Lead, Predictor};
use heli::continuous::{self, ContinuousAdaptation, Mode, OutputJacobian};
use heli::control::{
    Adaptation, ControlOutput, ControllerConfig, Estimates, GLaw, Gains, Law, Measurement,
};
use heli::plant::PlantParams;
use heli::projection::Projection;
use heli::reference::{RefKind, RefSample, Reference};
use heli::rig::{VelocityEstimator, VelocitySource};
use heli::{at, Vec2, Vec5};
use serde::{Deserialize, Serialize};
use timing::{Compensation, Decision, Timing};

pub mod md {
    include!(concat!(env!("OUT_DIR"), "/model_description.rs"));
}
use md::vr;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Controller {
    /// The configuration and reference read from the parameters (refreshed when one is set).
    cfg: ControllerConfig,
    reference: Option<Reference>,
    est: Estimates,
    /// The augmented error's auxiliary state (Co-Simulation; in Model Exchange the host owns it).
    xi: Vec2,
    /// `|det ĝ0|` below which an adaptation update is refused.
    det_min: f64,
    /// The output computed at the current communication point (what the step holds).
    last: ControlOutput,
    refused: i32,
    /// Model Exchange: the adaptation mode between events, the sign of det ĝ0 at the start, and
    /// the event indicators of the last `calculate`.
    mode: Mode,
    det_sign: f64,
    z: [f64; continuous::EVENT_INDICATORS],
    ramp: f64,
    /// Times of the recent mode switches: too many too close together is a chattering switch.
    switches: [f64; SWITCH_WINDOW],
    n_switches: u64,
    /// Sampling, rate estimation and output delay (the rig effects; off by default).
    timing: Timing,
}

fn timing(v: &Values) -> Result<Timing, String> {
    let source = match v.i(vr::VELOCITY_SOURCE) {
        1 => VelocitySource::Inputs,
        2 => VelocitySource::Filtered,
        3 => VelocitySource::BackwardDifference,
        x => {
            return Err(format!(
                "velocity_source = {x}: must be 1 (inputs), 2 (filtered) or 3 (backward_difference)"
            ));
        }
    };
    let est = VelocityEstimator::new(source, v.r(vr::VELOCITY_CUTOFF), v.r(vr::VELOCITY_DAMPING));
    est.validate()?;
    let period = v.r(vr::SAMPLE_PERIOD);
    if !(period.is_finite() && period >= 0.0) {
        return Err(format!(
            "sample_period = {period} s must be >= 0 (0: every communication point)"
        ));
    }
    let delay = v.i(vr::OUTPUT_DELAY);
    let delay =
        usize::try_from(delay).map_err(|_| format!("output_delay = {delay} must be >= 0 steps"))?;
    Ok(Timing::new(
        period,
        delay,
        est,
        compensation(v, source, period)?,
    ))
}

/// The controller's estimate of the motors' lag, checked.
fn tau_hat(v: &Values) -> Result<Vec2, String> {
    let tau = Vec2::new(v.r(vr::TAU_P_HAT), v.r(vr::TAU_Y_HAT));
    for (name, x) in [("tau_p_hat", tau.x), ("tau_y_hat", tau.y)] {
        if !(x.is_finite() && (0.0..=10.0).contains(&x)) {
            return Err(format!(
                "{name} = {x} s must be in [0, 10] (0: no lag on that axis)"
            ));
        }
    }
    Ok(tau)
}

/// Lag and delay compensation from the parameters: both act once per sample, so both need one.
fn compensation(v: &Values, source: VelocitySource, period: f64) -> Result<Compensation, String> {
    let (lag, delay) = (v.b(vr::LAG_COMPENSATION), v.b(vr::DELAY_COMPENSATION));
    if (lag || delay) && period <= 0.0 {
        let name = if lag {
            "lag_compensation"
        } else {
            "delay_compensation"
        };
        return Err(format!(
            "{name} needs sample_period > 0: it is a digital controller's compensation, computed once per sample (set sample_period to the rig's, e.g. 0.002 s)"
        ));
    }
    let tau = tau_hat(v)?;
    let lead = if lag {
        let tf = v.r(vr::LAG_FILTER);
        if !(tf.is_finite() && (1e-6..=10.0).contains(&tf)) {
            return Err(format!("lag_filter = {tf} s must be in [1e-6, 10]"));
        }
        Some(Lead::new(&tau, tf, period))
    } else {
        None
    };
    let predictor = if delay {
        let horizon = v.r(vr::PREDICTION_HORIZON);
        if !(horizon.is_finite() && (0.0..=1.0).contains(&horizon)) {
            return Err(format!(
                "prediction_horizon = {horizon} s must be in [0, 1]"
            ));
        }
        let rate_lag = match source {
            VelocitySource::Inputs => 0.0,
            VelocitySource::Filtered => {
                2.0 * v.r(vr::VELOCITY_DAMPING) / (std::f64::consts::TAU * v.r(vr::VELOCITY_CUTOFF))
            }
            VelocitySource::BackwardDifference => 0.5 * period,
        };
        Some(Predictor { horizon, rate_lag })
    } else {
        None
    };
    Ok(Compensation {
        lead,
        predictor,
        // Without lag compensation the predictor's motors follow the commands at once, unless
        // the user gave a lag: the estimate is the controller's model either way.
        tau_hat: tau,
    })
}

/// More than this many mode switches within [`SWITCH_SPAN`] seconds of model time is refused
/// rather than ground through (a hard switch sliding on its boundary).
const SWITCH_WINDOW: usize = 32;
const SWITCH_SPAN: f64 = 1e-3;

/// The locals mirroring Ŵ and ĝ0, in nalgebra's column-major storage order.
const W_HAT: [u32; 10] = [
    vr::W_HAT_1_1,
    vr::W_HAT_2_1,
    vr::W_HAT_3_1,
    vr::W_HAT_4_1,
    vr::W_HAT_5_1,
    vr::W_HAT_1_2,
    vr::W_HAT_2_2,
    vr::W_HAT_3_2,
    vr::W_HAT_4_2,
    vr::W_HAT_5_2,
];
const G_HAT: [u32; 4] = [vr::G_HAT_1_1, vr::G_HAT_2_1, vr::G_HAT_1_2, vr::G_HAT_2_2];
/// The augmented error's auxiliary state and its rate.
const XI: [u32; 2] = [vr::XI_THETA, vr::XI_PSI];
const DER_XI: [u32; 2] = [vr::DER_XI_THETA, vr::DER_XI_PSI];
/// Their rates, in the same order.
const DER_W_HAT: [u32; 10] = [
    vr::DER_W_HAT_1_1,
    vr::DER_W_HAT_2_1,
    vr::DER_W_HAT_3_1,
    vr::DER_W_HAT_4_1,
    vr::DER_W_HAT_5_1,
    vr::DER_W_HAT_1_2,
    vr::DER_W_HAT_2_2,
    vr::DER_W_HAT_3_2,
    vr::DER_W_HAT_4_2,
    vr::DER_W_HAT_5_2,
];
const DER_G_HAT: [u32; 4] = [
    vr::DER_G_HAT_1_1,
    vr::DER_G_HAT_2_1,
    vr::DER_G_HAT_1_2,
    vr::DER_G_HAT_2_2,
];

/// The knowns of the directional derivative in `heli::continuous::KNOWNS` order.
const KNOWNS: [u32; continuous::KNOWNS] = [
    vr::THETA,
    vr::PSI,
    vr::DTHETA,
    vr::DPSI,
    vr::THETA_REF,
    vr::PSI_REF,
    vr::DTHETA_REF,
    vr::DPSI_REF,
    vr::DDTHETA_REF,
    vr::DDPSI_REF,
    W_HAT[0],
    W_HAT[1],
    W_HAT[2],
    W_HAT[3],
    W_HAT[4],
    W_HAT[5],
    W_HAT[6],
    W_HAT[7],
    W_HAT[8],
    W_HAT[9],
    G_HAT[0],
    G_HAT[1],
    G_HAT[2],
    G_HAT[3],
    XI[0],
    XI[1],
];
const UNKNOWNS: [u32; 24] = [
    vr::VP,
    vr::VY,
    vr::S_THETA,
    vr::S_PSI,
    vr::E_THETA,
    vr::E_PSI,
    vr::THETA_D,
    vr::PSI_D,
    DER_W_HAT[0],
    DER_W_HAT[1],
    DER_W_HAT[2],
    DER_W_HAT[3],
    DER_W_HAT[4],
    DER_W_HAT[5],
    DER_W_HAT[6],
    DER_W_HAT[7],
    DER_W_HAT[8],
    DER_W_HAT[9],
    DER_G_HAT[0],
    DER_G_HAT[1],
    DER_G_HAT[2],
    DER_G_HAT[3],
    DER_XI[0],
    DER_XI[1],
];

fn read_estimates(v: &Values) -> Estimates {
    let mut est = Estimates {
        w: heli::Mat5x2::zeros(),
        g: heli::Mat2::zeros(),
    };
    for (x, r) in est.w.iter_mut().zip(W_HAT.iter()) {
        *x = v.r(*r);
    }
    for (x, r) in est.g.iter_mut().zip(G_HAT.iter()) {
        *x = v.r(*r);
    }
    est
}

fn read_xi(v: &Values) -> Vec2 {
    Vec2::new(v.r(XI[0]), v.r(XI[1]))
}

fn write_xi(v: &mut Values, xi: &Vec2) {
    v.set_r(XI[0], xi.x);
    v.set_r(XI[1], xi.y);
}

fn measurement(v: &Values) -> Measurement {
    let [theta, psi, dtheta, dpsi] = v.block::<4>(vr::THETA);
    Measurement {
        x: Vec2::new(theta, psi),
        dx: Vec2::new(dtheta, dpsi),
    }
}

// The blocks of consecutive references that `measurement` reads and `calculate` writes in one
// bounds check each.
const _: () = assert!(
    vr::PSI == vr::THETA + 1
        && vr::DTHETA == vr::THETA + 2
        && vr::DPSI == vr::THETA + 3
        && vr::VY == vr::VP + 1
        && vr::S_THETA == vr::VP + 2
        && vr::S_PSI == vr::VP + 3
        && vr::E_THETA == vr::VP + 4
        && vr::E_PSI == vr::VP + 5
        && vr::THETA_D == vr::VP + 6
        && vr::PSI_D == vr::VP + 7
        && vr::DPSI_EST == vr::DTHETA_EST + 1
);

/// Where the built-in reference has a corner (a jump of the reference or of one of the
/// derivatives the controller uses): the time events of Model Exchange.
fn corners(source: &Option<Reference>) -> [Option<f64>; 2] {
    match source {
        None => [None, None],
        Some(r) => match r.kind {
            RefKind::MinimumJerk => [Some(r.start), Some(r.start + r.duration)],
            RefKind::Step | RefKind::Sine => [Some(r.start), None],
        },
    }
}

fn nominal(v: &Values) -> PlantParams {
    PlantParams {
        m: v.r(vr::M_NOM),
        g: v.r(vr::G_NOM),
        l: v.r(vr::L_NOM),
        jp: v.r(vr::JP_NOM),
        dp: v.r(vr::DP_NOM),
        jy: v.r(vr::JY_NOM),
        dy: v.r(vr::DY_NOM),
        kpp: v.r(vr::KPP_NOM),
        kpy: v.r(vr::KPY_NOM),
        kyp: v.r(vr::KYP_NOM),
        kyy: v.r(vr::KYY_NOM),
    }
}

fn config(v: &Values) -> Result<ControllerConfig, String> {
    let law = match v.i(vr::LAW) {
        1 => Law::Srasmc,
        2 => Law::Smc,
        x => return Err(format!("law = {x}: must be 1 (srasmc) or 2 (smc)")),
    };
    let g_law = match v.i(vr::G_LAW) {
        1 => GLaw::AsPrinted,
        2 => GLaw::Transposed,
        x => {
            return Err(format!(
                "g_law = {x}: must be 1 (as_printed) or 2 (transposed)"
            ));
        }
    };
    let p_nom = nominal(v);
    let projection = if v.b(vr::PROJECTION) {
        Some(Projection::new(
            &Estimates::nominal(&p_nom),
            v.r(vr::W_HAT_RADIUS),
            v.r(vr::G_HAT_RADIUS_FRACTION),
            v.r(vr::PROJECTION_TOLERANCE),
        )?)
    } else {
        None
    };
    Ok(ControllerConfig {
        law,
        g_law,
        freeze_when_saturated: v.b(vr::FREEZE_WHEN_SATURATED),
        augmented_error: v.b(vr::AUGMENTED_ERROR),
        projection,
        gains: Gains {
            c: Vec2::new(v.r(vr::C_THETA), v.r(vr::C_PSI)),
            k: Vec2::new(v.r(vr::K_THETA), v.r(vr::K_PSI)),
            gamma1: Vec5::new(
                v.r(vr::GAMMA1_1),
                v.r(vr::GAMMA1_2),
                v.r(vr::GAMMA1_3),
                v.r(vr::GAMMA1_4),
                v.r(vr::GAMMA1_5),
            ),
            gamma2: Vec2::new(v.r(vr::GAMMA2_1), v.r(vr::GAMMA2_2)),
            eta: v.r(vr::ETA),
            epsilon: v.r(vr::EPSILON),
            sigma: v.r(vr::SIGMA),
            v_max: Vec2::new(v.r(vr::VP_MAX), v.r(vr::VY_MAX)),
        },
        p_nom,
    })
}

/// The built-in reference from the parameters, or `None` for the external reference inputs.
fn reference_source(v: &Values) -> Result<Option<Reference>, String> {
    let kind = match v.i(vr::REFERENCE) {
        1 => RefKind::MinimumJerk,
        2 => RefKind::Step,
        3 => RefKind::Sine,
        4 => return Ok(None),
        x => return Err(format!("reference = {x}: must be 1..4")),
    };
    Ok(Some(Reference {
        kind,
        target: Vec2::new(v.r(vr::THETA_TARGET), v.r(vr::PSI_TARGET)),
        start: v.r(vr::REF_START),
        duration: v.r(vr::REF_DURATION),
        sine_amp: Vec2::new(v.r(vr::SINE_AMP_THETA), v.r(vr::SINE_AMP_PSI)),
        sine_omega: v.r(vr::SINE_OMEGA),
    }))
}

/// The reference the controller tracks: the built-in one, stretched to a feasible duration when
/// `feasible_reference` is set (`heli::compensation::feasible_reference`).
fn tracked_reference(v: &Values, cfg: &ControllerConfig) -> Result<Option<Reference>, String> {
    let source = reference_source(v)?;
    match source {
        Some(r) if v.b(vr::FEASIBLE_REFERENCE) => {
            let margin = v.r(vr::REF_VOLTAGE_MARGIN);
            if !(margin.is_finite() && margin > 0.0 && margin <= 1.0) {
                return Err(format!("ref_voltage_margin = {margin} must be in (0, 1]"));
            }
            let tau = if v.b(vr::LAG_COMPENSATION) {
                tau_hat(v)?
            } else {
                Vec2::zeros()
            };
            Ok(Some(comp::feasible_reference(cfg, &r, &tau, margin)?))
        }
        other => Ok(other),
    }
}

/// What `ref_duration_used` shows: the tracked move's duration, or ref_duration.
fn duration_used(reference: &Option<Reference>, v: &Values) -> f64 {
    reference
        .as_ref()
        .map_or(v.r(vr::REF_DURATION), |r| r.duration)
}

fn reference_at(source: &Option<Reference>, v: &Values, t: f64) -> RefSample {
    match source {
        Some(r) => r.at(t),
        None => RefSample {
            x: Vec2::new(v.r(vr::THETA_REF), v.r(vr::PSI_REF)),
            dx: Vec2::new(v.r(vr::DTHETA_REF), v.r(vr::DPSI_REF)),
            ddx: Vec2::new(v.r(vr::DDTHETA_REF), v.r(vr::DDPSI_REF)),
        },
    }
}

fn write_estimates(v: &mut Values, est: &Estimates) {
    for (r, x) in W_HAT
        .iter()
        .zip(est.w.iter())
        .chain(G_HAT.iter().zip(est.g.iter()))
    {
        v.set_r(*r, *x);
    }
}

impl Controller {
    /// The dead zone's ramp in use: a sampled controller switches at its samples only, so it
    /// keeps the hard dead zone (as Co-Simulation does) and never slides on the boundary.
    fn ramp_in_use(&self) -> f64 {
        if self.timing.sampled() {
            0.0
        } else {
            self.ramp
        }
    }

    /// The adaptation mode the rates are reported in: in Model Exchange the mode of the last
    /// event; in Co-Simulation what the next step would do, short of its singularity check.
    fn mode_at(
        &self,
        me: bool,
        ad: &ContinuousAdaptation,
        est: &Estimates,
        out: &ControlOutput,
    ) -> Mode {
        if me {
            self.mode
        } else {
            ad.mode(Mode::Adapting, est, out)
        }
    }

    /// What the law acts on at a sample at `t`: the sampled angles `x` with the rates `rate`,
    /// and the reference `now`; with delay compensation both the prediction ahead.
    #[allow(clippy::too_many_arguments)]
    fn law_inputs(
        &self,
        cfg: &ControllerConfig,
        est: &Estimates,
        source: &Option<Reference>,
        x: &Vec2,
        rate: &Vec2,
        now: &RefSample,
        t: f64,
    ) -> (Measurement, RefSample) {
        let m = Measurement { x: *x, dx: *rate };
        let horizon = self.timing.horizon();
        if horizon > 0.0 {
            (
                self.timing.ahead(cfg, est, &m),
                comp::reference_ahead(source, now, t, horizon),
            )
        } else {
            (self.timing.ahead(cfg, est, &m), *now)
        }
    }

    fn validated(v: &Values) -> Result<(ControllerConfig, Estimates, f64), String> {
        let cfg = config(v)?;
        cfg.gains.validate()?;
        cfg.p_nom
            .validate()
            .map_err(|e| format!("nominal model: {e}"))?;
        let est = Estimates::nominal(&cfg.p_nom);
        let det = est.g.determinant().abs();
        if !(det.is_finite() && det > 0.0) {
            return Err(format!(
                "the nominal g0 is singular (det = {det}): no control law exists"
            ));
        }
        Ok((cfg, est, ControllerConfig::SINGULARITY_FRACTION * det))
    }
}

impl FmuModel for Controller {
    const MODEL_IDENTIFIER: &'static str = md::MODEL_IDENTIFIER;
    const GUID: &'static str = md::GUID;
    const VARIABLES: &'static [fmi_export::VarInfo] = md::VARIABLES;
    const LOG_CATEGORIES: &'static [&'static str] = md::LOG_CATEGORIES;
    const INSTANTIATION_TOKEN: &'static str = md::INSTANTIATION_TOKEN;
    const VARIABLES3: &'static [fmi_export::Var3] = md::VARIABLES3;
    const TIME_VR3: u32 = md::TIME_VR3;
    const DEPENDENCIES3: &'static [fmi_export::Dependency3] = md::DEPENDENCIES3;

    fn new() -> Self {
        let est = Estimates::nominal(&PlantParams::NOMINAL);
        Self {
            cfg: ControllerConfig::paper(),
            reference: None,
            det_min: ControllerConfig::SINGULARITY_FRACTION * est.g.determinant().abs(),
            est,
            xi: Vec2::zeros(),
            last: ControlOutput::default(),
            refused: 0,
            mode: Mode::DeadZone,
            det_sign: 1.0,
            z: [1.0; continuous::EVENT_INDICATORS],
            ramp: 1e-3,
            switches: [f64::NEG_INFINITY; SWITCH_WINDOW],
            n_switches: 0,
            timing: Timing::off(),
        }
    }

    fn update_parameters(&mut self, v: &Values) -> Result<(), String> {
        let cfg = config(v)?;
        cfg.gains.validate()?;
        let mut reference = reference_source(v)?;
        // A feasible reference's duration was chosen at initialization and stays: a tunable
        // parameter changed during the run must not move the reference under it.
        if v.b(vr::FEASIBLE_REFERENCE) {
            if let (Some(new), Some(old)) = (reference.as_mut(), self.reference.as_ref()) {
                if new.kind == RefKind::MinimumJerk && old.kind == RefKind::MinimumJerk {
                    new.duration = old.duration;
                }
            }
        }
        self.cfg = cfg;
        self.reference = reference;
        self.ramp = v.r(vr::DEAD_ZONE_RAMP);
        Ok(())
    }

    fn initialize(&mut self, v: &mut Values, _t0: f64, log: &mut Log) -> Result<(), String> {
        let (cfg, est, det_min) = Self::validated(v)?;
        let timing = timing(v)?;
        let reference = tracked_reference(v, &cfg)?;
        v.set_r(vr::REF_DURATION_USED, duration_used(&reference, v));
        *self = Self {
            cfg,
            reference,
            est,
            xi: Vec2::zeros(),
            det_min,
            last: ControlOutput::default(),
            refused: 0,
            mode: Mode::DeadZone,
            det_sign: est.g.determinant().signum(),
            z: [1.0; continuous::EVENT_INDICATORS],
            ramp: v.r(vr::DEAD_ZONE_RAMP),
            switches: [f64::NEG_INFINITY; SWITCH_WINDOW],
            n_switches: 0,
            timing,
        };
        write_estimates(v, &est);
        write_xi(v, &Vec2::zeros());
        v.set_i(vr::REFUSED_UPDATES, 0);
        v.set_i(vr::SATURATED_STEPS, 0);
        log.event(format!(
            "initialized: law {:?}, g_law {:?}, freeze_when_saturated {}, augmented_error {}, sigma {} (paper's lower bound {:.4}), {}",
            cfg.law,
            cfg.g_law,
            cfg.freeze_when_saturated,
            cfg.augmented_error,
            cfg.gains.sigma,
            cfg.gains.sigma_lower_bound(),
            match &cfg.projection {
                Some(p) => format!(
                    "projection onto |W_hat - W0| <= {} and |g_hat - g0| <= {:.4} (boundary layer {})",
                    p.w_radius, p.g_radius, p.tolerance
                ),
                None => "no projection".to_string(),
            }
        ));
        Ok(())
    }

    const STATES: &'static [u32] = md::STATES;
    const DERIVATIVES: &'static [u32] = md::DERIVATIVES;
    const EVENT_INDICATORS: usize = md::EVENT_INDICATORS;

    fn calculate(&mut self, v: &mut Values, ctx: Ctx, _log: &mut Log) -> Result<(), String> {
        let t = ctx.time;
        // In initialization mode parameters may still change: read them; afterwards use the
        // cached ones (by reference: they are a few hundred bytes).
        let fresh;
        let (cfg, source) = if ctx.initializing {
            let cfg = config(v)?;
            let reference = tracked_reference(v, &cfg)?;
            v.set_r(vr::REF_DURATION_USED, duration_used(&reference, v));
            fresh = (cfg, reference);
            (&fresh.0, &fresh.1)
        } else {
            (&self.cfg, &self.reference)
        };
        let me = ctx.interface == Interface::ModelExchange;
        let held;
        let est = if ctx.initializing {
            // The nominal parameters may still change in initialization mode: show the
            // estimates and output they imply without committing to them yet.
            held = Estimates::nominal(&cfg.p_nom);
            &held
        } else if me {
            // The host owns the continuous states.
            held = read_estimates(v);
            &held
        } else {
            &self.est
        };
        let m = measurement(v);
        let r = reference_at(source, v, t);
        let fail = |e| format!("no finite control output ({e:?}) at t = {t}");
        let (out, sent, rate) = if !ctx.initializing && me && self.timing.active() {
            // Model Exchange samples at time events (`event_update`); in between, and at every
            // trial point of the solver, the output is the held sample's. Before the first
            // event it previews the sample the first event will take, changing nothing.
            if self.timing.samples() == 0 {
                let rate = match self.timing.decide(t, &m.x, &m.dx) {
                    Decision::Sample(rate, _) => rate,
                    Decision::Hold(_) => m.dx,
                };
                let (sampled, ahead) = self.law_inputs(cfg, est, source, &m.x, &rate, &r, t);
                let out = cfg.output(est, &sampled, &ahead).map_err(fail)?;
                // The lead starts at rest on its first input: the first command is the output.
                (out, out.u, rate)
            } else {
                let out = self.timing.held_output();
                (out, self.timing.sent(), self.timing.rate())
            }
        } else if !ctx.initializing && !me && self.timing.active() {
            match self.timing.decide(t, &m.x, &m.dx) {
                Decision::Sample(rate, estimator) => {
                    let (sampled, ahead) = self.law_inputs(cfg, est, source, &m.x, &rate, &r, t);
                    let out = cfg.output(est, &sampled, &ahead).map_err(fail)?;
                    self.timing
                        .pending(t, out, estimator, rate, &cfg.gains.v_max);
                    (out, self.timing.sent(), rate)
                }
                Decision::Hold(out) => {
                    self.timing.held();
                    (out, self.timing.sent(), self.timing.rate())
                }
            }
        } else {
            let out = cfg.output(est, &m, &r).map_err(fail)?;
            (out, out.u, m.dx)
        };
        v.set_block(
            vr::VP,
            [
                sent.x, sent.y, out.s.x, out.s.y, out.e.x, out.e.y, r.x.x, r.x.y,
            ],
        );
        v.set_block(vr::DTHETA_EST, [rate.x, rate.y]);
        let motor = self.timing.motor();
        v.set_r(vr::MOTOR_P_HAT, motor.x);
        v.set_r(vr::MOTOR_Y_HAT, motor.y);
        v.set_b(vr::SATURATED, out.saturated);
        if ctx.initializing {
            write_estimates(v, est);
            write_xi(v, &Vec2::zeros());
        }
        self.last = out;
        Ok(())
    }

    fn calculate_derived(&mut self, v: &mut Values, ctx: Ctx) -> Result<(), String> {
        let t = ctx.time;
        let fresh;
        let (cfg, source, ramp) = if ctx.initializing {
            fresh = (config(v)?, reference_source(v)?);
            (&fresh.0, &fresh.1, v.r(vr::DEAD_ZONE_RAMP))
        } else {
            (&self.cfg, &self.reference, self.ramp_in_use())
        };
        let me = ctx.interface == Interface::ModelExchange;
        // The estimates `calculate` used for the current output.
        let (est, xi) = if ctx.initializing || me {
            (read_estimates(v), read_xi(v))
        } else {
            (self.est, self.xi)
        };
        let out = self.last;
        let ad = ContinuousAdaptation {
            cfg,
            det_min: self.det_min,
            det_sign: self.det_sign,
            ramp,
        };
        let view = cfg.adaptation_view(&out, &xi);
        let mode = self.mode_at(me, &ad, &est, &view);
        let (dw, dg) = ad.rates(mode, &est, &view);
        let dxi = cfg.xi_rate(&est, &out, &xi);
        // Everything is computed before anything is written: a failure changes nothing.
        let z = if me {
            let m = measurement(v);
            let r = reference_at(source, v, t);
            let raw = if self.timing.sampled() && self.timing.samples() > 0 {
                // Held with the output: the saturation indicators change only at samples.
                self.timing.held_raw()
            } else {
                continuous::unclamped(cfg, &est, &m, &r)
                    .map_err(|e| format!("no finite control output ({e:?}) at t = {t}"))?
            };
            Some(ad.indicators(mode, &est, &view, &raw))
        } else {
            None
        };
        let finite = dw
            .iter()
            .chain(dg.iter())
            .chain(dxi.iter())
            .all(|x| x.is_finite());
        if me && !finite {
            return Err(format!("the adaptation rates are not finite at t = {t}"));
        }
        if z.as_ref()
            .map_or(false, |z| !z.iter().all(|x| x.is_finite()))
        {
            return Err(format!(
                "an event indicator is not finite at t = {t} (estimates too large: det(g_hat) overflows)"
            ));
        }
        // In Co-Simulation the step refuses such an update (refused_updates); the rates shown
        // are then 0, because a value table never holds a non-finite number.
        let (dw, dg, dxi) = if finite {
            (dw, dg, dxi)
        } else {
            (heli::Mat5x2::zeros(), heli::Mat2::zeros(), Vec2::zeros())
        };
        for (r, x) in DER_W_HAT
            .iter()
            .zip(dw.iter())
            .chain(DER_G_HAT.iter().zip(dg.iter()))
            .chain(DER_XI.iter().zip(dxi.iter()))
        {
            v.set_r(*r, *x);
        }
        // Co-Simulation has no event indicators: the variables show 1 there.
        let shown = z.unwrap_or([1.0; continuous::EVENT_INDICATORS]);
        for (r, x) in [
            vr::Z_DEAD_ZONE,
            vr::Z_SATURATION_VP,
            vr::Z_SATURATION_VY,
            vr::Z_SINGULARITY,
        ]
        .iter()
        .zip(shown.iter())
        {
            v.set_r(*r, *x);
        }
        if let Some(z) = z {
            self.z = z;
        }
        Ok(())
    }

    fn model_exchange_supported(&self, _v: &Values) -> Result<(), String> {
        if self.timing.delays() {
            return Err("output_delay is not available in Model Exchange: it counts communication steps, which Model Exchange has none of. Use the Co-Simulation interface, or model the delay in the host".into());
        }
        if self.timing.estimates_rates() && !self.timing.sampled() {
            return Err("velocity_source other than inputs needs sample_period > 0 in Model Exchange: the estimate is computed from angle samples, taken at time events every sample_period. Set sample_period, or use the Co-Simulation interface".into());
        }
        match self.cfg.law {
            Law::Srasmc => Ok(()),
            Law::Smc => Err("law = smc is not available in Model Exchange: the sign(s) of eq. (4) makes the right-hand side discontinuous on s = 0, where the closed loop slides, so a variable-step solver would stop at an event every few microseconds (or step over the switching and integrate something else). Use the Co-Simulation interface, whose fixed step is the paper's sampled SMC, or law = srasmc".into()),
        }
    }

    fn event_indicators(&self, z: &mut [f64]) {
        for (o, x) in z.iter_mut().zip(self.z.iter()) {
            *o = *x;
        }
    }

    fn event_update(
        &mut self,
        v: &mut Values,
        t: f64,
        log: &mut Log,
    ) -> Result<EventUpdate, String> {
        let est = read_estimates(v);
        let xi = read_xi(v);
        if self.timing.sampled() && self.timing.due(t) {
            // A sample instant (a time event): the controller reads its inputs, computes and
            // holds its output until the next one; everything is computed before it is kept.
            let m = measurement(v);
            let r = reference_at(&self.reference, v, t);
            let fail = |e| format!("no finite control output ({e:?}) at t = {t}");
            if let Decision::Sample(rate, estimator) = self.timing.decide(t, &m.x, &m.dx) {
                self.timing.motor_to(t);
                let (sampled, ahead) =
                    self.law_inputs(&self.cfg, &est, &self.reference, &m.x, &rate, &r, t);
                let out = self.cfg.output(&est, &sampled, &ahead).map_err(fail)?;
                let raw = continuous::unclamped(&self.cfg, &est, &sampled, &ahead).map_err(fail)?;
                let v_max = self.cfg.gains.v_max;
                self.timing.take(t, out, raw, estimator, rate, &v_max);
                self.last = out;
            }
        }
        let out = self.last;
        let ad = ContinuousAdaptation {
            cfg: &self.cfg,
            det_min: self.det_min,
            det_sign: self.det_sign,
            ramp: self.ramp_in_use(),
        };
        let before = self.mode;
        let mode = ad.mode(before, &est, &self.cfg.adaptation_view(&out, &xi));
        if mode == Mode::Refused && before != Mode::Refused {
            if self.refused == 0 {
                log.warning(format!(
                    "t = {t}: det(g_hat) reached the singularity guard ({:.3e}) with the adaptation driving it further down; adaptation is off until it would move g_hat away again (counted in refused_updates; logged once)",
                    self.det_min
                ));
            }
            self.refused = self.refused.saturating_add(1);
        }
        if mode != before {
            let slot = (self.n_switches % SWITCH_WINDOW as u64) as usize;
            let oldest = self
                .switches
                .get(slot)
                .copied()
                .unwrap_or(f64::NEG_INFINITY);
            if t - oldest < SWITCH_SPAN {
                return Err(format!(
                    "t = {t}: the adaptation mode switched {SWITCH_WINDOW} times within {} s (now {before:?} -> {mode:?}): the closed loop slides on a switching surface, which a variable-step solver can only grind through; with dead_zone_ramp = {} set it > 0 (the dead zone), or switch freeze_when_saturated off",
                    t - oldest,
                    self.ramp
                ));
            }
            if let Some(s) = self.switches.get_mut(slot) {
                *s = t;
            }
            self.n_switches += 1;
            log.event(format!("t = {t}: adaptation mode {before:?} -> {mode:?}"));
        }
        self.mode = mode;
        v.set_b(vr::ADAPTING, mode == Mode::Adapting);
        v.set_i(vr::REFUSED_UPDATES, self.refused);
        let next = corners(&self.reference)
            .into_iter()
            .flatten()
            .chain(self.timing.next_sample())
            .filter(|c| *c > t)
            .reduce(f64::min);
        Ok(EventUpdate {
            states_changed: false,
            next_event_time: next,
        })
    }

    fn jacobian(&self, v: &Values, ctx: Ctx) -> Result<Jacobian, String> {
        let me = ctx.interface == Interface::ModelExchange;
        if self.timing.active() && me {
            // Between time events everything but the reference is held: the output and the
            // adaptation rates do not depend on the inputs; they depend on the states only
            // through the projection and the auxiliary state's own dynamics.
            let n = KNOWNS.len();
            let mut data = vec![0.0; UNKNOWNS.len() * n];
            if self.reference.is_none() {
                for row in 6..8 {
                    if let Some(d) = data.get_mut(row * n + continuous::K_REF + row - 6) {
                        *d = 1.0;
                    }
                }
            }
            let est = read_estimates(v);
            let xi = read_xi(v);
            let ad = ContinuousAdaptation {
                cfg: &self.cfg,
                det_min: self.det_min,
                det_sign: self.det_sign,
                ramp: self.ramp_in_use(),
            };
            let out = self.last;
            let jr = ad.held_rates_jacobian(self.mode, &est, &self.cfg.adaptation_view(&out, &xi));
            let jxi = self.cfg.xi_rate_jacobian(&est, &OutputJacobian::held(out));
            for (k, d) in data.iter_mut().enumerate().skip(8 * n) {
                let (row, col) = (k / n, k % n);
                *d = if row < 22 {
                    at(&jr, row - 8, col)
                } else {
                    at(&jxi, row - 22, col)
                };
            }
            return Ok(Jacobian {
                unknowns: &UNKNOWNS,
                knowns: &KNOWNS,
                data,
            });
        }
        if self.timing.active() {
            return Err("partial derivatives are not provided for a sampled controller in Co-Simulation (sample_period, output_delay or velocity_source set): its output is held, delayed or filtered, not a function of the current inputs".into());
        }
        let (est, xi) = if me {
            (read_estimates(v), read_xi(v))
        } else {
            (self.est, self.xi)
        };
        let m = measurement(v);
        let external = self.reference.is_none();
        let r = reference_at(&self.reference, v, ctx.time);
        let j = self
            .cfg
            .output_jacobian(&est, &m, &r)
            .map_err(|e| format!("no finite control output ({e:?}) at t = {}", ctx.time))?;
        let ad = ContinuousAdaptation {
            cfg: &self.cfg,
            det_min: self.det_min,
            det_sign: self.det_sign,
            ramp: self.ramp_in_use(),
        };
        let jv = self.cfg.adaptation_view_jacobian(&j, &xi);
        let mode = self.mode_at(me, &ad, &est, &jv.out);
        let jr = ad.rates_jacobian(mode, &est, &jv, &m);
        let jxi = self.cfg.xi_rate_jacobian(&est, &j);
        let n = KNOWNS.len();
        let mut data = vec![0.0; UNKNOWNS.len() * n];
        for (k, d) in data.iter_mut().enumerate() {
            let (row, col) = (k / n, k % n);
            // The reference inputs only act when the reference is external.
            if !external && (continuous::K_REF..continuous::K_W).contains(&col) {
                continue;
            }
            *d = match row {
                0 | 1 => at(&j.du, row, col),
                2 | 3 => at(&j.ds, row - 2, col),
                4 | 5 => at(&j.de, row - 4, col),
                6 | 7 => {
                    if external && col == continuous::K_REF + row - 6 {
                        1.0
                    } else {
                        0.0
                    }
                }
                8..=21 => at(&jr, row - 8, col),
                _ => at(&jxi, row - 22, col),
            };
        }
        Ok(Jacobian {
            unknowns: &UNKNOWNS,
            knowns: &KNOWNS,
            data,
        })
    }

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, log: &mut Log) -> Result<(), String> {
        if self.timing.active() {
            if let Some(w) = self.timing.commit(t, h) {
                log.warning(w);
            }
        }
        let outcome = self
            .cfg
            .adapt(&mut self.est, &mut self.xi, &self.last, h, self.det_min);
        if self.cfg.augmented_error {
            write_xi(v, &self.xi);
        }
        if outcome == Adaptation::Refused {
            if self.refused == 0 {
                log.warning(format!(
                    "t = {t}: an adaptation update would make g_hat (near-)singular, pass it through a singular matrix (det changes sign) or make an estimate non-finite; it was refused and the estimates kept (counted in refused_updates; logged once)"
                ));
            }
            self.refused = self.refused.saturating_add(1);
        }
        let applied = outcome == Adaptation::Applied;
        v.set_b(vr::ADAPTING, applied);
        v.set_i(vr::REFUSED_UPDATES, self.refused);
        // The flag as a host reads it at this point: `calculate` has run for the current inputs.
        v.set_i(
            vr::SATURATED_STEPS,
            v.i(vr::SATURATED_STEPS)
                .saturating_add(i32::from(v.b(vr::SATURATED))),
        );
        if applied {
            // Only an applied update changes the estimates (most steps sit in the dead zone).
            write_estimates(v, &self.est);
        }
        Ok(())
    }
}

fmi_export::export_fmu!(Controller);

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
    fn start_values_are_the_papers_gains() {
        let v = Values::from_start(md::VARIABLES);
        let cfg = config(&v).unwrap();
        assert_eq!(cfg, ControllerConfig::paper());
        assert_eq!(v.i(vr::REFERENCE), 1);
        assert_eq!(
            (
                v.r(vr::THETA_TARGET),
                v.r(vr::PSI_TARGET),
                v.r(vr::REF_DURATION)
            ),
            (0.3, 0.5, 1.0)
        );
    }

    #[test]
    fn state_vector_is_the_estimates_row_major() {
        // Row-major like FMI 3.0 arrays, so that both standards share one state vector.
        let mut states: Vec<u32> = W_HAT.iter().chain(G_HAT.iter()).copied().collect();
        states.sort();
        states.extend(XI);
        assert_eq!(md::STATES, states.as_slice());
        let mut ders: Vec<u32> = DER_W_HAT.iter().chain(DER_G_HAT.iter()).copied().collect();
        ders.sort();
        ders.extend(DER_XI);
        assert_eq!(md::DERIVATIVES, ders.as_slice());
        let all = || W_HAT.iter().chain(G_HAT.iter()).chain(XI.iter());
        let all_der = || {
            DER_W_HAT
                .iter()
                .chain(DER_G_HAT.iter())
                .chain(DER_XI.iter())
        };
        for (s, d) in md::STATES.iter().zip(md::DERIVATIVES) {
            let k = all().position(|x| x == s).unwrap();
            assert_eq!(all_der().nth(k), Some(d));
        }
        // The Jacobian's knowns and unknowns list the states and rates in heli's order.
        assert_eq!(
            &KNOWNS[continuous::K_W..],
            all().copied().collect::<Vec<_>>().as_slice()
        );
        assert_eq!(
            &UNKNOWNS[8..],
            all_der().copied().collect::<Vec<_>>().as_slice()
        );
    }

    #[test]
    fn estimate_tables_cover_all_locals() {
        let mut all: Vec<u32> = W_HAT.iter().chain(G_HAT.iter()).copied().collect();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), 14);
    }
}
