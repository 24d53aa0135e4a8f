//! One study run through the FMUs, reduced to its metrics while it runs: nothing is recorded
//! but what the metrics need, so that a chunk of thousands of runs never leaves Rust.
//!
//! The metrics are those of `python/heli2dof/scenarios/metrics.py` (the report's), computed as the run
//! goes; `python/heli2dof/study/engines.py` computes the same ones from fmpy's arrays, and a
//! test holds the two engines to each other.

use crate::scenario::RunSpec;
use crate::spectrum::{HF_CUTOFF_HZ, hf_rms};
use crate::{MEASURED, Pair, SENSORS, grid, start};

/// Beyond this angle (rad) the beam has spun around: the run is stopped as diverged, as the
/// report's metrics call such a run unbounded.
pub const BOUND_ANGLE: f64 = 10.0;

/// The metric columns, in the order of [`Outcome::metrics`].
pub const METRICS: [&str; 21] = [
    "max_error_pct",
    "max_error_theta_pct",
    "max_error_psi_pct",
    "rms_error_pct",
    "rms_error_theta_pct",
    "rms_error_psi_pct",
    "settling_time_s",
    "settling_time_theta_s",
    "settling_time_psi_s",
    "total_variation_V",
    "total_variation_Vp_V",
    "total_variation_Vy_V",
    "peak_voltage_V",
    "peak_Vp_V",
    "peak_Vy_V",
    "hf_rms_V",
    "hf_rms_Vp_V",
    "hf_rms_Vy_V",
    "saturated_fraction",
    "refused_updates",
    "bounded",
];

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    Ok,
    /// Left the bound angle, or a state stopped being finite.
    Diverged(String),
    /// An FMU call failed (a refused parameter, a failed step): its message.
    Error(String),
}

impl Status {
    pub fn label(&self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Diverged(_) => "diverged",
            Status::Error(_) => "error",
        }
    }

    pub fn message(&self) -> &str {
        match self {
            Status::Ok => "",
            Status::Diverged(m) | Status::Error(m) => m,
        }
    }
}

/// A run's metrics (NaN where a figure does not exist: no settling, a diverged run's errors).
#[derive(Debug, Clone)]
pub struct Outcome {
    pub status: Status,
    pub metrics: [f64; METRICS.len()],
}

/// The controller's reference settings, read back from the instance after initialization (what
/// the run really used, whatever was set).
struct Reference {
    kind: i32,
    t0: f64,
    duration: f64,
    target: [f64; 2],
}

impl Reference {
    const MINIMUM_JERK: i32 = 1;
    const STEP: i32 = 2;

    /// Errors count from the end of the move; a step is judged after the same 1-s window.
    fn after(&self) -> f64 {
        match self.kind {
            Self::STEP => self.t0 + self.duration.max(1.0),
            Self::MINIMUM_JERK => self.t0 + self.duration,
            _ => self.t0,
        }
    }

    fn settles(&self, axis: usize) -> bool {
        matches!(self.kind, Self::MINIMUM_JERK | Self::STEP)
            && self.target.get(axis).is_some_and(|&x| x != 0.0)
    }
}

/// Streaming figures of one channel.
#[derive(Default)]
struct Channel {
    max_err: f64,
    sum_sq: f64,
    n_after: usize,
    last_outside: Option<usize>,
    peak: f64,
    tv: f64,
    last_u: Option<f64>,
    /// Every output, for its spectrum at the end (80 kB for a 10-s run at 1 ms), if asked.
    keep_u: bool,
    u: Vec<f64>,
}

impl Channel {
    fn new(keep_u: bool, n: usize) -> Self {
        Self {
            keep_u,
            u: Vec::with_capacity(n),
            ..Self::default()
        }
    }

    #[inline(always)]
    fn push(&mut self, k: usize, after: bool, x: f64, xd: f64, target: f64, u: f64) {
        let e = x - xd;
        if after {
            self.max_err = self.max_err.max(e.abs());
            self.sum_sq += e * e;
            self.n_after += 1;
        }
        if (x - target).abs() > 0.02 * target.abs() {
            self.last_outside = Some(k);
        }
        self.peak = self.peak.max(u.abs());
        if let Some(prev) = self.last_u {
            self.tv += (u - prev).abs();
        }
        self.last_u = Some(u);
        if self.keep_u {
            self.u.push(u);
        }
    }

    /// (max error %, RMS error %, settling time s) as the report defines them.
    fn errors(&self, target: f64, settles: bool, t: &[f64], t0: f64) -> [f64; 3] {
        let amp = if target != 0.0 { target.abs() } else { 1.0 };
        let (max, rms) = if self.n_after > 0 {
            (
                self.max_err / amp * 100.0,
                (self.sum_sq / self.n_after as f64).sqrt() / amp * 100.0,
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        let settling = if !settles {
            f64::NAN
        } else {
            match self.last_outside {
                None => 0.0,
                Some(last) => t.get(last + 1).map_or(f64::NAN, |&tn| tn - t0),
            }
        };
        [max, rms, settling]
    }
}

/// Worse of two figures; NaN (never settled, no samples) wins, as the report counts it infinite.
fn worst(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// One closed-loop run of `spec` through the pair: the coupling of `simulate`, with only the
/// signals the metrics need read back, stopped as soon as it diverges; with `hf`, the voltages' RMS
/// above 10 Hz too.
pub fn run(pair: &Pair, spec: &RunSpec, hf: bool) -> Outcome {
    match run_inner(pair, spec, hf) {
        Ok(o) => o,
        Err(e) => Outcome {
            status: Status::Error(e),
            metrics: [f64::NAN; METRICS.len()],
        },
    }
}

fn run_inner(pair: &Pair, spec: &RunSpec, hf: bool) -> Result<Outcome, String> {
    let t = grid(spec.stop_time, spec.step);
    let (mut plant, mut ctrl) = start(pair, spec)?;
    let y_vr = pair.plant.vrs(&[
        MEASURED[0],
        MEASURED[1],
        MEASURED[2],
        MEASURED[3],
        SENSORS[0],
        SENSORS[1],
        SENSORS[2],
        SENSORS[3],
    ])?;
    let u_vr = pair.plant.vrs(&["Vp", "Vy"])?;
    let c_in = pair.controller.vrs(&MEASURED)?;
    let c_out = pair.controller.vrs(&["Vp", "Vy", "theta_d", "psi_d"])?;
    let sat_vr = pair.controller.vrs(&["saturated"])?;
    // The steps taken from a saturated point, counted by the controller: the flag itself is
    // read once, at the last point, instead of at every point.
    let sat_steps_vr = pair.controller.vrs(&["saturated_steps"])?;
    let ref_vr = pair.controller.vrs(&[
        "ref_start",
        "ref_duration_used",
        "theta_target",
        "psi_target",
    ])?;
    let kind_vr = pair.controller.vrs(&["reference"])?;
    let refused_vr = pair.controller.vrs(&["refused_updates"])?;

    let mut r4 = [0.0; 4];
    ctrl.get_real(&ref_vr, &mut r4)?;
    let mut kind = [0i32; 1];
    ctrl.get_integer(&kind_vr, &mut kind)?;
    let reference = Reference {
        kind: kind[0],
        t0: r4[0],
        duration: r4[1],
        target: [r4[2], r4[3]],
    };
    let after_t = reference.after();

    let mut y = [0.0; 8];
    let mut out = [0.0; 4];
    // The RMS above 10 Hz costs about 15 % of a run (its transforms): only on request.
    let keep = if hf { t.len() } else { 0 };
    let mut ch = [Channel::new(hf, keep), Channel::new(hf, keep)];
    let mut status = Status::Ok;
    for (k, &tk) in t.iter().enumerate() {
        plant.time = tk;
        ctrl.time = tk;
        plant.get_real(&y_vr, &mut y)?;
        let (theta, psi) = (y[0], y[1]);
        if !y.iter().all(|v| v.is_finite())
            || theta.abs() >= BOUND_ANGLE
            || psi.abs() >= BOUND_ANGLE
        {
            status = Status::Diverged(format!(
                "left |angle| < {BOUND_ANGLE} rad at t = {tk} s (theta = {theta}, psi = {psi})"
            ));
            break;
        }
        ctrl.set_real(&c_in, y.get(4..).unwrap_or_default())?;
        ctrl.get_real(&c_out, &mut out)?;
        plant.set_real(&u_vr, out.get(..2).unwrap_or_default())?;
        let after = tk >= after_t;
        ch[0].push(k, after, theta, out[2], reference.target[0], out[0]);
        ch[1].push(k, after, psi, out[3], reference.target[1], out[1]);
        if let Some(&next) = t.get(k + 1) {
            ctrl.do_step(tk, next - tk)?;
            plant.do_step(tk, next - tk)?;
        }
    }
    let mut refused = [0i32; 1];
    ctrl.get_integer(&refused_vr, &mut refused)?;
    let mut m = [f64::NAN; METRICS.len()];
    let bounded = status == Status::Ok;
    if bounded {
        let (mut steps, mut last) = ([0i32; 1], [0i32; 1]);
        ctrl.get_integer(&sat_steps_vr, &mut steps)?;
        ctrl.get_boolean(&sat_vr, &mut last)?;
        let saturated = i64::from(steps[0]) + i64::from(last[0] != 0);
        let [a, b] = &ch;
        let ea = a.errors(reference.target[0], reference.settles(0), &t, reference.t0);
        let eb = b.errors(reference.target[1], reference.settles(1), &t, reference.t0);
        let (ha, hb) = if hf {
            (
                hf_rms(&t, &a.u, HF_CUTOFF_HZ),
                hf_rms(&t, &b.u, HF_CUTOFF_HZ),
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        m = [
            worst(ea[0], eb[0]),
            ea[0],
            eb[0],
            worst(ea[1], eb[1]),
            ea[1],
            eb[1],
            worst(ea[2], eb[2]),
            ea[2],
            eb[2],
            a.tv + b.tv,
            a.tv,
            b.tv,
            a.peak.max(b.peak),
            a.peak,
            b.peak,
            worst(ha, hb),
            ha,
            hb,
            saturated as f64 / t.len().max(1) as f64,
            f64::from(refused[0]),
            1.0,
        ];
    } else if let Some(slot) = m.last_mut() {
        *slot = 0.0;
    }
    Ok(Outcome { status, metrics: m })
}
