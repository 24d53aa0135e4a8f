//! The controller as a rig runs it: sampled at its own period, with its rates estimated from
//! the angle samples, and its output reaching the amplifier whole communication steps late.
//!
//! A sample is decided in `calculate` (which a host may call several times at one communication
//! point) and committed in `do_step`, so that repeated reads see the same sample and the FMU
//! state between the two stays consistent.

use heli::compensation::{motor_after, Lead, Predictor};
use heli::control::{ControlOutput, ControllerConfig, Estimates, Measurement};
use heli::plant::saturate;
use heli::rig::{VelocityEstimator, VelocitySource};
use heli::Vec2;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pending {
    t: f64,
    out: ControlOutput,
    estimator: VelocityEstimator,
    rate: Vec2,
    /// The output before clamping (Model Exchange's saturation indicators).
    raw: Vec2,
    /// What goes to the amplifier: the law's output, through the lead when the lag is
    /// compensated; and the lead after this sample.
    command: Vec2,
    lead: Option<Lead>,
}

/// What the controller does about the rig (`heli::compensation`); all off by default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Compensation {
    pub lead: Option<Lead>,
    pub predictor: Option<Predictor>,
    /// The controller's estimate of the motors' lag (its motor model, and the lead's zero).
    pub tau_hat: Vec2,
}

impl Compensation {
    pub const OFF: Self = Self {
        lead: None,
        predictor: None,
        tau_hat: Vec2::new(0.0, 0.0),
    };
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// 0: a sample at every communication point.
    period: f64,
    estimator: VelocityEstimator,
    first: f64,
    last: f64,
    samples: u64,
    held: ControlOutput,
    held_rate: Vec2,
    held_raw: Vec2,
    held_command: Vec2,
    pending: Option<Pending>,
    /// The outputs of the last `line.len()` communication points, oldest at `head`.
    line: Vec<Vec2>,
    head: usize,
    warned_period: bool,
    comp: Compensation,
    /// The controller's estimate of the motors' output now (its commands through `tau_hat`).
    motor: Vec2,
    /// The last communication step [s] (0 before the first): the delay line's time base.
    step: f64,
    /// Model Exchange: the time of `motor`.
    motor_at: f64,
}

/// What the controller computes at a communication point.
pub enum Decision {
    /// Compute a new output using these rates (the estimator's or the inputs'); the estimator
    /// after this sample goes back with the output to [`Timing::sampled`].
    Sample(Vec2, VelocityEstimator),
    /// Keep the output of the last sample.
    Hold(ControlOutput),
}

impl Timing {
    pub fn new(
        period: f64,
        delay: usize,
        estimator: VelocityEstimator,
        comp: Compensation,
    ) -> Self {
        Self {
            period,
            estimator,
            first: f64::NEG_INFINITY,
            last: f64::NEG_INFINITY,
            samples: 0,
            held: ControlOutput::default(),
            held_rate: Vec2::zeros(),
            held_raw: Vec2::zeros(),
            held_command: Vec2::zeros(),
            pending: None,
            line: vec![Vec2::zeros(); delay],
            head: 0,
            warned_period: false,
            comp,
            motor: Vec2::zeros(),
            step: 0.0,
            motor_at: f64::NEG_INFINITY,
        }
    }

    pub fn off() -> Self {
        Self::new(
            0.0,
            0,
            VelocityEstimator::new(VelocitySource::Inputs, 20.0, 0.85),
            Compensation::OFF,
        )
    }

    /// Whether anything differs from the paper's controller (a sample at every communication
    /// point, rates from the inputs, no delay).
    pub fn active(&self) -> bool {
        self.period > 0.0
            || !self.line.is_empty()
            || self.estimator.source != VelocitySource::Inputs
    }

    /// Whether it samples at all (a period), rather than at every point or evaluation.
    pub fn sampled(&self) -> bool {
        self.period > 0.0
    }

    /// Whether it delays its output.
    pub fn delays(&self) -> bool {
        !self.line.is_empty()
    }

    pub fn estimates_rates(&self) -> bool {
        self.estimator.source != VelocitySource::Inputs
    }

    /// Samples taken so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The next sample instant (with a period and after the first sample).
    pub fn next_sample(&self) -> Option<f64> {
        (self.period > 0.0 && self.samples > 0)
            .then_some(self.first + self.samples as f64 * self.period)
    }

    pub fn held_output(&self) -> ControlOutput {
        self.held
    }

    pub fn held_raw(&self) -> Vec2 {
        self.held_raw
    }

    pub fn due(&self, t: f64) -> bool {
        if self.samples == 0 || self.period == 0.0 {
            return true;
        }
        let next = self.first + self.samples as f64 * self.period;
        t >= next - 1e-6 * self.period
    }

    /// At communication point `t` with angle inputs `x` and rate inputs `dx`: a new sample, or
    /// the held output. Changes nothing: the caller reports the outcome (`sampled`, `held`).
    pub fn decide(&self, t: f64, x: &Vec2, dx: &Vec2) -> Decision {
        if !self.due(t) {
            return Decision::Hold(self.held);
        }
        let (estimate, estimator) = self.estimator.sample(x, t - self.last);
        let rate = match self.estimator.source {
            VelocitySource::Inputs => *dx,
            _ => estimate,
        };
        Decision::Sample(rate, estimator)
    }

    /// The command for the law's output `u` (clamped to `v_max` after the lead), and the lead
    /// after it.
    fn command(&self, u: &Vec2, v_max: &Vec2) -> (Vec2, Option<Lead>) {
        match &self.comp.lead {
            Some(lead) => {
                let (y, next) = lead.apply(u);
                (saturate(&y, v_max).0, Some(next))
            }
            None => (*u, None),
        }
    }

    /// The sample at `t` gave `out`: it is pending until `commit`.
    pub fn pending(
        &mut self,
        t: f64,
        out: ControlOutput,
        estimator: VelocityEstimator,
        rate: Vec2,
        v_max: &Vec2,
    ) {
        let (command, lead) = self.command(&out.u, v_max);
        self.pending = Some(Pending {
            t,
            out,
            estimator,
            rate,
            raw: out.u,
            command,
            lead,
        });
    }

    /// Model Exchange: the sample at the time event `t` is final at once (`raw` is the output
    /// before clamping, for the saturation indicators).
    #[allow(clippy::too_many_arguments)]
    pub fn take(
        &mut self,
        t: f64,
        out: ControlOutput,
        raw: Vec2,
        estimator: VelocityEstimator,
        rate: Vec2,
        v_max: &Vec2,
    ) {
        self.motor_to(t);
        let (command, lead) = self.command(&out.u, v_max);
        self.accept(Pending {
            t,
            out,
            estimator,
            rate,
            raw,
            command,
            lead,
        });
    }

    fn accept(&mut self, p: Pending) {
        if self.samples == 0 {
            self.first = p.t;
        }
        self.estimator = p.estimator;
        self.held = p.out;
        self.held_rate = p.rate;
        self.held_raw = p.raw;
        self.held_command = p.command;
        if p.lead.is_some() {
            self.comp.lead = p.lead;
        }
        self.last = p.t;
        self.samples = if self.period > 0.0 {
            // Instants skipped by a long step are not made up for later.
            let k = ((p.t - self.first) / self.period + 1e-6).floor();
            // Saturating: a step of 1e300 s over a 1-ms period is a count no u64 holds (the
            // cast saturates at u64::MAX, and one more must not overflow).
            if k.is_finite() && k >= 0.0 {
                (k as u64).saturating_add(1)
            } else {
                self.samples.saturating_add(1)
            }
        } else {
            self.samples.saturating_add(1)
        };
    }

    /// The current point holds the last sample's output.
    pub fn held(&mut self) {
        self.pending = None;
    }

    /// The rate shown for the current point.
    pub fn rate(&self) -> Vec2 {
        self.pending.as_ref().map_or(self.held_rate, |p| p.rate)
    }

    /// The command of the current point: the pending sample's, or the held one.
    fn current_command(&self) -> Vec2 {
        self.pending
            .as_ref()
            .map_or(self.held_command, |p| p.command)
    }

    /// What reaches the amplifier now: the command of `output_delay` steps ago, or the current one.
    pub fn sent(&self) -> Vec2 {
        self.line
            .get(self.head)
            .copied()
            .unwrap_or_else(|| self.current_command())
    }

    /// The controller's estimate of the motors' output now.
    pub fn motor(&self) -> Vec2 {
        self.motor
    }

    /// Model Exchange: the motors' estimate brought to `t` under the held command (no delay line
    /// there: the held command acted since the last sample). Before a sample's prediction, which
    /// needs the estimate at the sample; a second call at the same time changes nothing.
    pub fn motor_to(&mut self, t: f64) {
        if self.samples > 0 && t > self.motor_at {
            self.motor = motor_after(
                &self.motor,
                &self.held_command,
                &self.comp.tau_hat,
                t - self.motor_at,
            );
        }
        self.motor_at = self.motor_at.max(t);
    }

    /// The predictor's horizon (0 without delay compensation).
    pub fn horizon(&self) -> f64 {
        self.comp.predictor.map_or(0.0, |p| p.horizon)
    }

    /// The measurement the law acts on: `m` itself, or with delay compensation the state
    /// predicted over the horizon under the commands already on their way (the delay line's,
    /// then the one in force).
    pub fn ahead(&self, cfg: &ControllerConfig, est: &Estimates, m: &Measurement) -> Measurement {
        match &self.comp.predictor {
            None => *m,
            Some(p) => {
                let n = self.line.len();
                let queue = |k: usize| {
                    if k < n {
                        self.line.get((self.head + k) % n).copied()
                    } else {
                        None
                    }
                };
                // The command in force before this sample: a repeated decision at one point
                // must not see the pending sample's own command.
                let hold = self.held_command;
                let ahead = p.predict(
                    cfg,
                    est,
                    m,
                    &self.motor,
                    &self.comp.tau_hat,
                    queue,
                    self.step,
                    &hold,
                );
                // Estimates that have run away can make the model's prediction overflow: the
                // law then acts on the measurement, as without the predictor, rather than fail.
                if ahead.x.iter().chain(ahead.dx.iter()).all(|v| v.is_finite()) {
                    ahead
                } else {
                    *m
                }
            }
        }
    }

    /// End of the communication point `t` (the step from it starts): the pending sample becomes
    /// the held one and `u`, the output computed at this point, enters the delay line. Returns a
    /// warning the first time the step is longer than the sample period.
    pub fn commit(&mut self, t: f64, h: f64) -> Option<String> {
        // `calculate` ran at this point just before the step (the layer guarantees it), so a
        // pending sample is this point's. Its time is the FMU's own clock, which `decide` used;
        // the master's `t` may differ from it by rounding.
        let applied = self.sent();
        if let Some(p) = self.pending.take() {
            self.accept(p);
        }
        // The amplifier holds `applied` over this step: the motors' estimate follows it.
        if h.is_finite() && h > 0.0 {
            self.motor = motor_after(&self.motor, &applied, &self.comp.tau_hat, h);
            self.step = h;
        }
        let u = self.held_command;
        if let Some(slot) = self.line.get_mut(self.head) {
            *slot = u;
            self.head = (self.head + 1) % self.line.len();
        }
        if self.period > 0.0 && h > self.period * (1.0 + 1e-9) && !self.warned_period {
            self.warned_period = true;
            return Some(format!(
                "t = {t}: the communication step {h} s is longer than sample_period = {} s; the controller samples at most once per communication point",
                self.period
            ));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn out(u: f64) -> ControlOutput {
        ControlOutput {
            u: Vec2::new(u, -u),
            ..ControlOutput::default()
        }
    }

    #[test]
    fn samples_every_other_point_and_delays_by_whole_steps() {
        let est = VelocityEstimator::new(VelocitySource::Inputs, 20.0, 0.85);
        let mut t = Timing::new(2e-3, 1, est, Compensation::OFF);
        let mut sent = vec![];
        let mut sampled = vec![];
        for k in 0..6 {
            let time = k as f64 * 1e-3;
            match t.decide(time, &Vec2::zeros(), &Vec2::zeros()) {
                Decision::Sample(rate, e) => {
                    sampled.push(k);
                    t.pending(time, out(k as f64), e, rate, &Vec2::new(24.0, 24.0));
                }
                Decision::Hold(_) => t.held(),
            }
            sent.push(t.sent().x);
            assert!(t.commit(time, 1e-3).is_none());
        }
        assert_eq!(sampled, vec![0, 2, 4]);
        // Held between samples, one step late, 0 V before the first output arrives.
        assert_eq!(sent, vec![0.0, 0.0, 0.0, 2.0, 2.0, 4.0]);
    }

    #[test]
    fn a_repeated_decision_at_one_point_is_the_same_sample() {
        let est = VelocityEstimator::new(VelocitySource::BackwardDifference, 20.0, 0.85);
        let mut t = Timing::new(0.0, 0, est, Compensation::OFF);
        if let Decision::Sample(rate, e) = t.decide(0.0, &Vec2::new(1.0, 0.0), &Vec2::zeros()) {
            t.pending(
                0.0,
                ControlOutput::default(),
                e,
                rate,
                &Vec2::new(24.0, 24.0),
            );
        }
        t.commit(0.0, 1e-3);
        let a = t.decide(1e-3, &Vec2::new(1.002, 0.0), &Vec2::zeros());
        let b = t.decide(1e-3, &Vec2::new(1.002, 0.0), &Vec2::zeros());
        match (a, b) {
            (Decision::Sample(a, _), Decision::Sample(b, _)) => {
                assert_eq!(a, b);
                assert!((a.x - 2.0).abs() < 1e-9);
            }
            _ => panic!("both are samples"),
        }
    }
}
