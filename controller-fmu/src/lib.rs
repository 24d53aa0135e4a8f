//! `Heli2DofController`: SRASMC (eq. 11) or conventional SMC (eq. 4).
//!
//! The output is a direct function of the inputs at the communication point; over a step the
//! inputs and the output are held and the adaptation law is integrated exactly under that hold.
#![deny(unsafe_code)]

use fmi2_export::{FmuModel, Log, Values};
use heli::control::{
    Adaptation, ControlOutput, ControllerConfig, Estimates, GLaw, Gains, Law, Measurement,
};
use heli::plant::PlantParams;
use heli::reference::{RefKind, RefSample, Reference};
use heli::{Vec2, Vec5};
use serde::{Deserialize, Serialize};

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
    /// `|det ĝ0|` below which an adaptation update is refused.
    det_min: f64,
    /// The output computed at the current communication point (what the step holds).
    last: ControlOutput,
    refused: i32,
}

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
    Ok(ControllerConfig {
        law,
        g_law,
        freeze_when_saturated: v.b(vr::FREEZE_WHEN_SATURATED),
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
            v_max: v.r(vr::V_MAX),
        },
        p_nom: nominal(v),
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
    const VARIABLES: &'static [fmi2_export::VarInfo] = md::VARIABLES;
    const LOG_CATEGORIES: &'static [&'static str] = md::LOG_CATEGORIES;

    fn new() -> Self {
        let est = Estimates::nominal(&PlantParams::NOMINAL);
        Self {
            cfg: ControllerConfig::paper(),
            reference: None,
            det_min: ControllerConfig::SINGULARITY_FRACTION * est.g.determinant().abs(),
            est,
            last: ControlOutput::default(),
            refused: 0,
        }
    }

    fn update_parameters(&mut self, v: &Values) -> Result<(), String> {
        let cfg = config(v)?;
        cfg.gains.validate()?;
        self.cfg = cfg;
        self.reference = reference_source(v)?;
        Ok(())
    }

    fn initialize(&mut self, v: &mut Values, _t0: f64, log: &mut Log) -> Result<(), String> {
        let (cfg, est, det_min) = Self::validated(v)?;
        *self = Self {
            cfg,
            reference: reference_source(v)?,
            est,
            det_min,
            last: ControlOutput::default(),
            refused: 0,
        };
        write_estimates(v, &est);
        v.set_i(vr::REFUSED_UPDATES, 0);
        log.event(format!(
            "initialized: law {:?}, g_law {:?}, freeze_when_saturated {}, sigma {} (paper's lower bound {:.4})",
            cfg.law,
            cfg.g_law,
            cfg.freeze_when_saturated,
            cfg.gains.sigma,
            cfg.gains.sigma_lower_bound()
        ));
        Ok(())
    }

    fn calculate(
        &mut self,
        v: &mut Values,
        t: f64,
        initializing: bool,
        _log: &mut Log,
    ) -> Result<(), String> {
        // In initialization mode parameters may still change: read them; afterwards use the
        // cached ones (by reference: they are a few hundred bytes).
        let fresh;
        let (cfg, source) = if initializing {
            fresh = (config(v)?, reference_source(v)?);
            (&fresh.0, &fresh.1)
        } else {
            (&self.cfg, &self.reference)
        };
        let mut est = self.est;
        if initializing {
            // The nominal parameters may still change in initialization mode: show the
            // estimates and output they imply without committing to them yet.
            est = Estimates::nominal(&cfg.p_nom);
        }
        let m = Measurement {
            x: Vec2::new(v.r(vr::THETA), v.r(vr::PSI)),
            dx: Vec2::new(v.r(vr::DTHETA), v.r(vr::DPSI)),
        };
        let r = reference_at(source, v, t);
        let out = cfg
            .output(&est, &m, &r)
            .map_err(|e| format!("no finite control output ({e:?}) at t = {t}"))?;
        v.set_r(vr::VP, out.u.x);
        v.set_r(vr::VY, out.u.y);
        v.set_r(vr::S_THETA, out.s.x);
        v.set_r(vr::S_PSI, out.s.y);
        v.set_r(vr::E_THETA, out.e.x);
        v.set_r(vr::E_PSI, out.e.y);
        v.set_r(vr::THETA_D, r.x.x);
        v.set_r(vr::PSI_D, r.x.y);
        v.set_b(vr::SATURATED, out.saturated);
        if initializing {
            write_estimates(v, &est);
        }
        self.last = out;
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, log: &mut Log) -> Result<(), String> {
        let outcome = self.cfg.adapt(&mut self.est, &self.last, h, self.det_min);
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
        if applied {
            // Only an applied update changes the estimates (most steps sit in the dead zone).
            write_estimates(v, &self.est);
        }
        Ok(())
    }
}

fmi2_export::export_fmu!(Controller);

#[cfg(test)]
mod tests {
    use super::*;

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
    fn estimate_tables_cover_all_locals() {
        let mut all: Vec<u32> = W_HAT.iter().chain(G_HAT.iter()).copied().collect();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), 14);
    }
}
