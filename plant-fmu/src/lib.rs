//! `Heli2DofPlant`: eq. (1). In Co-Simulation it is integrated inside fmi2DoStep with the
//! inputs held over the step; in Model Exchange the host integrates the four states from the
//! derivatives computed here.
#![deny(unsafe_code)]

use fmi_export::{Ctx, FmuModel, Jacobian, Log, Values};
use heli::integrator::{Method, PlantState, SineDisturbance, StepInputs, advance};
use heli::plant::{Coefficients, PlantParams, saturate};
use heli::{Vec2, at};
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
    v_max: f64,
    dist: SineDisturbance,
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
    PlantState {
        x: Vec2::new(v.r(vr::THETA), v.r(vr::PSI)),
        dx: Vec2::new(v.r(vr::DTHETA), v.r(vr::DPSI)),
    }
}

fn initial_state(v: &Values) -> PlantState {
    PlantState {
        x: Vec2::new(v.r(vr::THETA0), v.r(vr::PSI0)),
        dx: Vec2::new(v.r(vr::DTHETA0), v.r(vr::DPSI0)),
    }
}

fn write_state(v: &mut Values, s: &PlantState) {
    v.set_r(vr::THETA, s.x.x);
    v.set_r(vr::PSI, s.x.y);
    v.set_r(vr::DTHETA, s.dx.x);
    v.set_r(vr::DPSI, s.dx.y);
}

fn applied_voltages(v: &Values, v_max: f64) -> Vec2 {
    saturate(&Vec2::new(v.r(vr::VP), v.r(vr::VY)), v_max).0
}

const UNKNOWNS: &[u32] = &[
    vr::THETA,
    vr::PSI,
    vr::DTHETA,
    vr::DPSI,
    vr::DDTHETA,
    vr::DDPSI,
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
            v_max: 24.0,
            dist: SineDisturbance::default(),
        }
    }

    fn update_parameters(&mut self, v: &Values) -> Result<(), String> {
        self.v_max = v.r(vr::V_MAX);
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
        *self = Self {
            params: p,
            coef: Coefficients::of(&p),
            method,
            h_max: v.r(vr::H_MAX),
            v_max: v.r(vr::V_MAX),
            dist: disturbance(v),
        };
        write_state(v, &s0);
        log.event(format!(
            "initialized: {method:?}, h_max = {} s, parameters {p:?}",
            self.h_max
        ));
        Ok(())
    }

    const STATES: &'static [u32] = md::STATES;
    const DERIVATIVES: &'static [u32] = md::DERIVATIVES;
    const EVENT_INDICATORS: usize = md::EVENT_INDICATORS;

    fn calculate(&mut self, v: &mut Values, ctx: Ctx, _log: &mut Log) -> Result<(), String> {
        let v_max = if ctx.initializing {
            write_state(v, &initial_state(v));
            v.r(vr::V_MAX)
        } else {
            self.v_max
        };
        let u = applied_voltages(v, v_max);
        v.set_r(vr::VP_APPLIED, u.x);
        v.set_r(vr::VY_APPLIED, u.y);
        Ok(())
    }

    fn calculate_derived(&mut self, v: &mut Values, ctx: Ctx) -> Result<(), String> {
        // In initialization mode parameters may still change: read them, not the cache.
        let (coef, dist) = if ctx.initializing {
            (Coefficients::of(&params(v)), disturbance(v))
        } else {
            (self.coef, self.dist)
        };
        let s = state(v);
        let u = Vec2::new(v.r(vr::VP_APPLIED), v.r(vr::VY_APPLIED));
        let d = Vec2::new(v.r(vr::D_THETA), v.r(vr::D_PSI)) + dist.at(ctx.time);
        let a = coef.acceleration(&s.x, &s.dx, &u, &d);
        if !a.iter().all(|x| x.is_finite()) {
            return Err(format!(
                "eq. (1) gives a non-finite acceleration at t = {} (state {s:?}, voltages {u:?}, disturbance {d:?})",
                ctx.time
            ));
        }
        v.set_r(vr::DDTHETA, a.x);
        v.set_r(vr::DDPSI, a.y);
        Ok(())
    }

    fn jacobian(&self, v: &Values, _ctx: Ctx) -> Result<Jacobian, String> {
        let s = state(v);
        let raw = Vec2::new(v.r(vr::VP), v.r(vr::VY));
        let u = applied_voltages(v, self.v_max);
        let j = self.coef.acceleration_jacobian(&s.x, &s.dx, &u);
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
        for i in 0..2 {
            let row = 4 + i;
            // Voltages: flat where the plant clamps them.
            for (k, r) in raw.iter().enumerate() {
                if r.abs() <= self.v_max {
                    put(row, k, at(&j.u, i, k));
                }
            }
            put(row, 2 + i, 1.0);
            put(row, 4, at(&j.state, i, 0));
            put(row, 6, at(&j.state, i, 1));
            put(row, 7, at(&j.state, i, 2));
        }
        Ok(Jacobian {
            unknowns: UNKNOWNS,
            knowns: KNOWNS,
            data,
        })
    }

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, _log: &mut Log) -> Result<(), String> {
        let inputs = StepInputs {
            params: &self.params,
            u: Vec2::new(v.r(vr::VP_APPLIED), v.r(vr::VY_APPLIED)),
            d_ext: Vec2::new(v.r(vr::D_THETA), v.r(vr::D_PSI)),
            d_int: &self.dist,
        };
        let next = advance(self.method, &inputs, t, &state(v), h, self.h_max);
        if !next.x.iter().chain(next.dx.iter()).all(|x| x.is_finite()) {
            return Err(format!(
                "the plant state became non-finite (inputs {inputs:?}); state kept at t = {t}"
            ));
        }
        write_state(v, &next);
        Ok(())
    }
}

fmi_export::export_fmu!(Plant);

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn start_values_are_the_papers_nominal_parameters() {
        let v = Values::from_start(md::VARIABLES);
        assert_eq!(params(&v), PlantParams::NOMINAL);
        assert_eq!(v.r(vr::V_MAX), 24.0);
        assert_eq!(v.r(vr::D_OMEGA), 2.5);
        assert_eq!(v.i(vr::INTEGRATOR), 3);
    }
}
