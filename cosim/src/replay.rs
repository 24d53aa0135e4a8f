//! The plant alone, its voltages replayed from a record: what an identification simulates. A
//! window of a lab's record (times, the voltages it applied, held between samples as the rig's
//! converter holds them) runs through the plant FMU from the state and the parameters given,
//! and gives the plant's angles at the record's times. Times are taken from the window's first:
//! the plant is time-invariant apart from its sine disturbance, which an identification leaves off.

use crate::fmu::Fmu;
use std::collections::BTreeMap;
use toml::Value;

/// A window of a record: its sample times and the voltages applied from each sample to the next.
pub struct Window {
    pub time: Vec<f64>,
    pub vp: Vec<f64>,
    pub vy: Vec<f64>,
}

/// The plant's angles `(theta, psi)` at a window's sample times.
pub struct Angles {
    pub theta: Vec<f64>,
    pub psi: Vec<f64>,
}

/// Replay `window` through `plant` with the parameter and start values `values` (names of the
/// plant's model description: `theta0`, `dpsi0`, `Vp_lag0`, `Kpp`, `tau_p`, ...).
pub fn replay(
    plant: &Fmu,
    values: &BTreeMap<String, Value>,
    window: &Window,
) -> Result<Angles, String> {
    let n = window.time.len();
    if window.vp.len() != n || window.vy.len() != n || n < 2 {
        return Err(format!(
            "a window needs at least 2 samples and as many voltages as times: {} times, {} Vp, {} Vy",
            n,
            window.vp.len(),
            window.vy.len()
        ));
    }
    let t0 = window.time.first().copied().unwrap_or_default();
    let stop = window.time.last().copied().unwrap_or_default() - t0;
    let mut slave = plant.instantiate("replay")?;
    slave.setup(stop)?;
    slave.enter_init()?;
    slave.set_named(values)?;
    slave.exit_init()?;
    let y_vr = plant.vrs(&["theta", "psi"])?;
    let u_vr = plant.vrs(&["Vp", "Vy"])?;
    let mut y = [0.0; 2];
    let mut out = Angles {
        theta: Vec::with_capacity(n),
        psi: Vec::with_capacity(n),
    };
    for k in 0..n {
        let tk = window.time.get(k).copied().unwrap_or_default() - t0;
        slave.time = tk;
        slave.get_real(&y_vr, &mut y)?;
        out.theta.push(y[0]);
        out.psi.push(y[1]);
        if let Some(&next) = window.time.get(k + 1) {
            let u = [
                window.vp.get(k).copied().unwrap_or_default(),
                window.vy.get(k).copied().unwrap_or_default(),
            ];
            slave.set_real(&u_vr, &u)?;
            slave.do_step(tk, next - t0 - tk)?;
        }
    }
    Ok(out)
}
