//! The closed loop without any FMI: the same arithmetic, in the same order, as the two FMUs
//! coupled by the project's masters. It is the performance floor of `cargo xtask bench` and the
//! bit-exact reference of the import tests.

use crate::control::{ControlOutput, ControllerConfig, Estimates, Measurement};
use crate::integrator::{advance, Method, PlantState, SineDisturbance, StepInputs};
use crate::plant::{Coefficients, PlantParams};
use crate::reference::Reference;
use crate::Vec2;

/// One closed-loop run's setting.
#[derive(Debug, Clone, Copy)]
pub struct Setup {
    pub plant: PlantParams,
    pub disturbance: SineDisturbance,
    pub v_max_plant: Vec2,
    pub method: Method,
    pub h_max: f64,
    pub controller: ControllerConfig,
    pub reference: Reference,
}

/// What is recorded at each communication point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub state: PlantState,
    pub out: ControlOutput,
}

/// Communication points `start + h k`, the last one clamped to `stop` (as the masters do).
pub fn time_grid(start: f64, stop: f64, h: f64) -> Vec<f64> {
    let n = ((stop - start) / h - 1e-9).ceil().max(0.0) as usize;
    let mut t: Vec<f64> = (0..=n).map(|k| start + h * k as f64).collect();
    if let Some(last) = t.last_mut() {
        *last = stop;
    }
    t
}

/// Run the loop over `grid`, calling `record` at every point. Returns `None` if the controller
/// has no finite output (the FMU would report fmi2Error there).
pub fn run(s: &Setup, grid: &[f64], mut record: impl FnMut(&Sample)) -> Option<()> {
    let mut est = Estimates::nominal(&s.controller.p_nom);
    let det_min = ControllerConfig::SINGULARITY_FRACTION * est.g.determinant().abs();
    let mut xi = Vec2::zeros();
    let coef = Coefficients::of(&s.plant);
    let mut state = PlantState::default();
    // The FMUs' clock after a step is the master's point plus the step (which can differ from
    // the next grid point in the last bit); the controller's reference is evaluated on it.
    let mut fmu_time = grid.first().copied().unwrap_or(0.0);
    for (k, &t) in grid.iter().enumerate() {
        let m = Measurement {
            x: state.x,
            dx: state.dx,
        };
        let out = s
            .controller
            .output(&est, &m, &s.reference.at(fmu_time))
            .ok()?;
        record(&Sample { state, out });
        let next = match grid.get(k + 1) {
            Some(&next) => next,
            None => break,
        };
        let h = next - t;
        s.controller.adapt(&mut est, &mut xi, &out, h, det_min);
        let (u, _) = crate::plant::saturate(&out.u, &s.v_max_plant);
        let inputs = StepInputs {
            coef: &coef,
            u,
            d_ext: Vec2::zeros(),
            d_int: &s.disturbance,
        };
        state = advance(s.method, &inputs, t, &state, h, s.h_max);
        fmu_time = t + h;
    }
    Some(())
}
