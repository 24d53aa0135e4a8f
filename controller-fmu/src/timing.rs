//! The controller as a rig runs it: sampled at its own period, with its rates estimated from
//! the angle samples, and its output reaching the amplifier whole communication steps late.
//!
//! A sample is decided in `calculate` (which a host may call several times at one communication
//! point) and committed in `do_step`, so that repeated reads see the same sample and the FMU
//! state between the two stays consistent.

use heli::control::ControlOutput;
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
    pending: Option<Pending>,
    /// The outputs of the last `line.len()` communication points, oldest at `head`.
    line: Vec<Vec2>,
    head: usize,
    warned_period: bool,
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
    pub fn new(period: f64, delay: usize, estimator: VelocityEstimator) -> Self {
        Self {
            period,
            estimator,
            first: f64::NEG_INFINITY,
            last: f64::NEG_INFINITY,
            samples: 0,
            held: ControlOutput::default(),
            held_rate: Vec2::zeros(),
            held_raw: Vec2::zeros(),
            pending: None,
            line: vec![Vec2::zeros(); delay],
            head: 0,
            warned_period: false,
        }
    }

    pub fn off() -> Self {
        Self::new(
            0.0,
            0,
            VelocityEstimator::new(VelocitySource::Inputs, 20.0, 0.85),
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

    /// The sample at `t` gave `out`: it is pending until `commit`.
    pub fn pending(
        &mut self,
        t: f64,
        out: ControlOutput,
        estimator: VelocityEstimator,
        rate: Vec2,
    ) {
        self.pending = Some(Pending {
            t,
            out,
            estimator,
            rate,
            raw: out.u,
        });
    }

    /// Model Exchange: the sample at the time event `t` is final at once (`raw` is the output
    /// before clamping, for the saturation indicators).
    pub fn take(
        &mut self,
        t: f64,
        out: ControlOutput,
        raw: Vec2,
        estimator: VelocityEstimator,
        rate: Vec2,
    ) {
        self.accept(Pending {
            t,
            out,
            estimator,
            rate,
            raw,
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

    /// What reaches the amplifier now: the output of `output_delay` steps ago, or `u` itself.
    pub fn sent(&self, u: &Vec2) -> Vec2 {
        self.line.get(self.head).copied().unwrap_or(*u)
    }

    /// End of the communication point `t` (the step from it starts): the pending sample becomes
    /// the held one and `u`, the output computed at this point, enters the delay line. Returns a
    /// warning the first time the step is longer than the sample period.
    pub fn commit(&mut self, t: f64, h: f64, u: &Vec2) -> Option<String> {
        // `calculate` ran at this point just before the step (the layer guarantees it), so a
        // pending sample is this point's. Its time is the FMU's own clock, which `decide` used;
        // the master's `t` may differ from it by rounding.
        if let Some(p) = self.pending.take() {
            self.accept(p);
        }
        if let Some(slot) = self.line.get_mut(self.head) {
            *slot = *u;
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
        let mut t = Timing::new(2e-3, 1, est);
        let mut sent = vec![];
        let mut sampled = vec![];
        for k in 0..6 {
            let time = k as f64 * 1e-3;
            let u = match t.decide(time, &Vec2::zeros(), &Vec2::zeros()) {
                Decision::Sample(rate, e) => {
                    sampled.push(k);
                    t.pending(time, out(k as f64), e, rate);
                    out(k as f64)
                }
                Decision::Hold(o) => {
                    t.held();
                    o
                }
            };
            sent.push(t.sent(&u.u).x);
            assert!(t.commit(time, 1e-3, &u.u).is_none());
        }
        assert_eq!(sampled, vec![0, 2, 4]);
        // Held between samples, one step late, 0 V before the first output arrives.
        assert_eq!(sent, vec![0.0, 0.0, 0.0, 2.0, 2.0, 4.0]);
    }

    #[test]
    fn a_repeated_decision_at_one_point_is_the_same_sample() {
        let est = VelocityEstimator::new(VelocitySource::BackwardDifference, 20.0, 0.85);
        let mut t = Timing::new(0.0, 0, est);
        if let Decision::Sample(rate, e) = t.decide(0.0, &Vec2::new(1.0, 0.0), &Vec2::zeros()) {
            t.pending(0.0, ControlOutput::default(), e, rate);
        }
        t.commit(0.0, 1e-3, &Vec2::zeros());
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
