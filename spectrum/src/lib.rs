//! The RMS of a signal above a cut-off frequency, as `python/heli2dof/scenarios/metrics.py::hf_rms` (the
//! report's) computes it with `scipy.signal.welch`: Welch's estimate of the one-sided power
//! spectral density with 2-s periodic Hann segments overlapping by half, each with its
//! least-squares line removed, averaged, and integrated from the cut-off (exclusive) to the
//! Nyquist frequency. The transform is rustfft's; a test holds the result to scipy's.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

/// Above the closed loop's bandwidth: what is there is chattering or noise (the report's).
pub const HF_CUTOFF_HZ: f64 = 10.0;

/// The RMS above `cutoff` [Hz] of `u`, sampled at the times `t`; NaN where the report has none
/// (fewer than 64 samples, a non-finite sample, or a grid that is not uniform but for its last
/// interval).
pub fn hf_rms(t: &[f64], u: &[f64], cutoff: f64) -> f64 {
    let n = u.len();
    if n < 64 || t.len() != n || !u.iter().all(|x| x.is_finite()) {
        return f64::NAN;
    }
    let dt: Vec<f64> = t.iter().zip(t.iter().skip(1)).map(|(a, b)| b - a).collect();
    let Some(&dt0) = dt.first() else {
        return f64::NAN;
    };
    let inner = match dt.split_last() {
        Some((_, rest)) if !rest.is_empty() => rest,
        _ => &dt[..],
    };
    let (lo, hi) = inner
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if hi - lo > 1e-9 * dt0 {
        return f64::NAN;
    }
    let fs = 1.0 / dt0;
    let nperseg = n.min((2.0 * fs).round() as usize);
    let noverlap = nperseg / 2;
    let step = nperseg - noverlap;
    let segments = (n - noverlap) / step;
    if nperseg < 2 || segments == 0 {
        return f64::NAN;
    }
    let win: Vec<f64> = (0..nperseg)
        .map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / nperseg as f64).cos())
        .collect();
    let scale = 1.0 / (fs * win.iter().map(|w| w * w).sum::<f64>());
    let fft = FftPlanner::new().plan_fft_forward(nperseg);
    let bins = nperseg / 2 + 1;
    let mut psd = vec![0.0; bins];
    let mut buf = vec![Complex::new(0.0, 0.0); nperseg];
    for s in 0..segments {
        let Some(seg) = u.get(s * step..s * step + nperseg) else {
            return f64::NAN;
        };
        let (a, b) = line(seg);
        for (k, ((c, x), w)) in buf.iter_mut().zip(seg).zip(&win).enumerate() {
            *c = Complex::new((x - (a + b * k as f64)) * w, 0.0);
        }
        fft.process(&mut buf);
        for (p, c) in psd.iter_mut().zip(&buf) {
            *p += c.norm_sqr() * scale;
        }
    }
    // One-sided: every bin but the zero-frequency one (and the Nyquist one, for an even length)
    // carries its negative-frequency twin.
    let last = if nperseg.is_multiple_of(2) {
        bins - 1
    } else {
        bins
    };
    let df = fs / nperseg as f64;
    let mut sum = 0.0;
    for (k, p) in psd.iter().enumerate() {
        let f = k as f64 * df;
        if f > cutoff {
            let twice = if k >= 1 && k < last { 2.0 } else { 1.0 };
            sum += twice * p / segments as f64;
        }
    }
    (sum * df).sqrt()
}

/// The least-squares line `a + b k` through `y` at k = 0, 1, ...
fn line(y: &[f64]) -> (f64, f64) {
    let n = y.len() as f64;
    let km = (n - 1.0) / 2.0;
    let ym = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (k, v) in y.iter().enumerate() {
        let dk = k as f64 - km;
        sxy += dk * (v - ym);
        sxx += dk * dk;
    }
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (ym - b * km, b)
}
