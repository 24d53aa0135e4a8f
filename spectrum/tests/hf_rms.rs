//! hf_rms against signals whose answer is known (a test beside the crate rather than inside it:
//! a unit-test build would compile rustfft's generic code a second time).

use heli_spectrum::{HF_CUTOFF_HZ, hf_rms};

fn grid(n: usize, h: f64) -> Vec<f64> {
    (0..n).map(|k| k as f64 * h).collect()
}

#[test]
fn a_sine_above_the_cut_off_has_its_rms_and_one_below_has_none() {
    let t = grid(10_001, 1e-3);
    let hf: Vec<f64> = t
        .iter()
        .map(|&x| 2.0 * (2.0 * std::f64::consts::PI * 50.0 * x).sin())
        .collect();
    let lf: Vec<f64> = t
        .iter()
        .map(|&x| 2.0 * (2.0 * std::f64::consts::PI * 2.0 * x).sin())
        .collect();
    // A sine of amplitude 2 has an RMS of sqrt 2; Hann leakage spreads it by a bin or two.
    assert!((hf_rms(&t, &hf, HF_CUTOFF_HZ) - 2f64.sqrt()).abs() < 1e-3);
    assert!(hf_rms(&t, &lf, HF_CUTOFF_HZ) < 1e-3);
    // A ramp is removed by the detrending: nothing above the cut-off.
    let ramp: Vec<f64> = t.iter().map(|&x| 3.0 + 0.5 * x).collect();
    assert!(hf_rms(&t, &ramp, HF_CUTOFF_HZ) < 1e-9);
}

#[test]
fn too_short_non_finite_or_non_uniform_gives_nan() {
    let t = grid(63, 1e-3);
    assert!(hf_rms(&t, &vec![1.0; 63], 10.0).is_nan());
    let mut t = grid(200, 1e-3);
    let mut u = vec![1.0; 200];
    u[7] = f64::NAN;
    assert!(hf_rms(&t, &u, 10.0).is_nan());
    u[7] = 1.0;
    t[100] += 1e-4;
    assert!(hf_rms(&t, &u, 10.0).is_nan());
    // A short last interval (the grid's end at the stop time) is allowed.
    let mut t = grid(200, 1e-3);
    t[199] -= 5e-4;
    assert!(hf_rms(&t, &u, 10.0).is_finite());
}
