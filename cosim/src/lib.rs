//! `heli-cosim`: the fmpy master of `python/heli2dof/masters/cosim.py`, call for call, in Rust through
//! the FMUs' C ABI (`fmu`). Same scenario file, same call order, same CSV columns, so its results can
//! be compared bit for bit with the Python master's, and its speed shows the FMUs' own cost.
// Only `fmu`, the FMI host, calls into C (and says so at its top).
#![deny(unsafe_code)]

pub mod floor;
pub mod fmu;
pub mod replay;
pub mod scenario;
pub use heli_spectrum as spectrum;
pub mod study;

use fmu::Fmu;
use scenario::RunSpec;
use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::Path;
use toml::Value;

/// The plant's true states, which are also the names of the controller's inputs.
pub const MEASURED: [&str; 4] = ["theta", "psi", "dtheta", "dpsi"];
/// What the plant's sensors report (the true states unless a rig effect is on): the feedback.
pub const SENSORS: [&str; 4] = ["theta_meas", "psi_meas", "dtheta_meas", "dpsi_meas"];
pub const CONTROLLER_OUT: [&str; 8] = [
    "Vp", "Vy", "s_theta", "s_psi", "e_theta", "e_psi", "theta_d", "psi_d",
];
pub const ESTIMATES: [&str; 14] = [
    "W_hat_1_1",
    "W_hat_2_1",
    "W_hat_3_1",
    "W_hat_4_1",
    "W_hat_5_1",
    "W_hat_1_2",
    "W_hat_2_2",
    "W_hat_3_2",
    "W_hat_4_2",
    "W_hat_5_2",
    "g_hat_1_1",
    "g_hat_2_1",
    "g_hat_1_2",
    "g_hat_2_2",
];

/// The augmented error's auxiliary state: recorded always, in a CSV only for runs that use it.
pub const AUXILIARY: [&str; 2] = ["xi_theta", "xi_psi"];

/// The two imported FMUs.
pub struct Pair {
    pub plant: Fmu,
    pub controller: Fmu,
}

impl Pair {
    pub fn load(dir: &Path) -> Result<Self, String> {
        Ok(Self {
            plant: Fmu::load(&dir.join("Heli2DofPlant.fmu"))?,
            controller: Fmu::load(&dir.join("Heli2DofController.fmu"))?,
        })
    }
}

/// Recorded columns in CSV order.
pub struct Columns {
    pub names: Vec<String>,
    pub data: Vec<Vec<f64>>,
}

impl Columns {
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .and_then(|i| self.data.get(i))
            .map(Vec::as_slice)
    }

    /// Shortest round-trip decimal for every value: parses back to the same bits.
    pub fn write_csv(&self, path: &Path) -> Result<(), String> {
        let tmp = path.with_extension("csv.tmp");
        let mut f =
            std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(|e| e.to_string())?);
        let rows = self.data.first().map_or(0, Vec::len);
        let io = |e: std::io::Error| e.to_string();
        writeln!(f, "{}", self.names.join(",")).map_err(io)?;
        for r in 0..rows {
            let line: Vec<String> = self
                .data
                .iter()
                .map(|c| format!("{:?}", c.get(r).copied().unwrap_or(f64::NAN)))
                .collect();
            writeln!(f, "{}", line.join(",")).map_err(io)?;
        }
        f.flush().map_err(io)?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(|e| e.to_string())
    }
}

/// Communication points, exactly as the fmpy master computes them.
pub fn grid(stop: f64, h: f64) -> Vec<f64> {
    heli::closed_loop::time_grid(0.0, stop, h)
}

/// Instantiate and initialize both FMUs for `spec`, as `cosim.py` does.
pub(crate) fn start<'a>(
    pair: &'a Pair,
    spec: &RunSpec,
) -> Result<(fmu::Slave<'a>, fmu::Slave<'a>), String> {
    let mut plant = pair.plant.instantiate("plant")?;
    let mut ctrl = pair.controller.instantiate("controller")?;
    plant.setup(spec.stop_time)?;
    ctrl.setup(spec.stop_time)?;
    plant.enter_init()?;
    ctrl.enter_init()?;
    let mut pvals: BTreeMap<String, Value> = BTreeMap::new();
    for (k, f) in &spec.plant_scale {
        pvals.insert(k.clone(), Value::Float(pair.plant.start(k)? * f));
    }
    pvals.extend(spec.plant.clone());
    plant.set_named(&pvals)?;
    let mut cvals = spec.controller.clone();
    cvals.insert("law".into(), Value::String(spec.law.clone()));
    ctrl.set_named(&cvals)?;
    plant.exit_init()?;
    ctrl.exit_init()?;
    Ok((plant, ctrl))
}

/// The coupling alone (read y, set it, read u, set it, step both): what a master that records
/// nothing else pays. Returns (time, theta, psi, dtheta, dpsi, Vp, Vy) per point.
pub fn couple(pair: &Pair, spec: &RunSpec) -> Result<Vec<[f64; 7]>, String> {
    let t = grid(spec.stop_time, spec.step);
    let (mut plant, mut ctrl) = start(pair, spec)?;
    let y_vr = pair.plant.vrs(&MEASURED)?;
    let m_vr = pair.plant.vrs(&SENSORS)?;
    let u_vr = pair.plant.vrs(&["Vp", "Vy"])?;
    let c_in = pair.controller.vrs(&MEASURED)?;
    let c_out = pair.controller.vrs(&["Vp", "Vy"])?;
    let (mut y, mut ym, mut u) = ([0.0; 4], [0.0; 4], [0.0; 2]);
    let mut out = Vec::with_capacity(t.len());
    for (k, &tk) in t.iter().enumerate() {
        plant.get_real(&y_vr, &mut y)?;
        plant.get_real(&m_vr, &mut ym)?;
        ctrl.set_real(&c_in, &ym)?;
        ctrl.get_real(&c_out, &mut u)?;
        plant.set_real(&u_vr, &u)?;
        out.push([tk, y[0], y[1], y[2], y[3], u[0], u[1]]);
        if let Some(&next) = t.get(k + 1) {
            ctrl.do_step(tk, next - tk)?;
            plant.do_step(tk, next - tk)?;
        }
    }
    Ok(out)
}

/// What `cosim.py`'s `simulate` returns for a run: every recorded signal by name (the plant's
/// states and sensor outputs, the controller's outputs, estimates and flags, the disturbance
/// inputs), and the controller's reference settings as the run used them.
pub struct Recorded {
    pub columns: Columns,
    pub controller_params: Vec<(String, f64)>,
}

/// The controller's reference settings and limits the metrics need (`cosim.REFERENCE_PARAMS`).
pub const REFERENCE_PARAMS: [&str; 7] = [
    "theta_target",
    "psi_target",
    "ref_start",
    "ref_duration",
    "Vp_max",
    "Vy_max",
    "ref_duration_used",
];

/// One closed-loop run: the call sequence of `cosim.py`'s `simulate`, every signal recorded.
pub fn record(pair: &Pair, spec: &RunSpec) -> Result<Recorded, String> {
    let t = grid(spec.stop_time, spec.step);
    let (mut plant, mut ctrl) = start(pair, spec)?;

    let y_vr = pair.plant.vrs(&MEASURED)?;
    let m_vr = pair.plant.vrs(&SENSORS)?;
    let u_vr = pair.plant.vrs(&["Vp", "Vy"])?;
    let c_in = pair.controller.vrs(&MEASURED)?;
    let rec_names: Vec<&str> = CONTROLLER_OUT
        .iter()
        .chain(ESTIMATES.iter())
        .chain(AUXILIARY.iter())
        .copied()
        .collect();
    let rec_vr = pair.controller.vrs(&rec_names)?;
    let flag_vr = pair.controller.vrs(&["adapting", "saturated"])?;
    let refused_vr = pair.controller.vrs(&["refused_updates"])?;
    let d_vr = pair.plant.vrs(&["d_theta", "d_psi"])?;

    let n = t.len();
    let mut y = [0.0; 4];
    let mut ym = [0.0; 4];
    let mut rec = vec![0.0; rec_vr.len()];
    let mut flags = [0i32; 2];
    let mut refused = [0i32; 1];
    let mut d = [0.0; 2];
    // Recorded in the order below, one column per value read.
    let recorded: Vec<&str> = ["time"]
        .into_iter()
        .chain(MEASURED)
        .chain(SENSORS)
        .chain(rec_names.iter().copied())
        .chain([
            "adapting",
            "saturated",
            "refused_updates",
            "d_theta",
            "d_psi",
        ])
        .collect();
    // Row-major while running (one contiguous append per point), columns at the end.
    let width = recorded.len();
    let mut rows: Vec<f64> = Vec::with_capacity(n * width);
    for k in 0..n {
        let tk = t.get(k).copied().unwrap_or_default();
        plant.time = tk;
        ctrl.time = tk;
        plant.get_real(&y_vr, &mut y)?;
        plant.get_real(&m_vr, &mut ym)?;
        ctrl.set_real(&c_in, &ym)?;
        ctrl.get_real(&rec_vr, &mut rec)?;
        plant.set_real(&u_vr, rec.get(..2).unwrap_or_default())?;
        ctrl.get_boolean(&flag_vr, &mut flags)?;
        ctrl.get_integer(&refused_vr, &mut refused)?;
        plant.get_real(&d_vr, &mut d)?;
        rows.push(tk);
        rows.extend_from_slice(&y);
        rows.extend_from_slice(&ym);
        rows.extend_from_slice(&rec);
        rows.extend_from_slice(&[
            f64::from(flags[0]),
            f64::from(flags[1]),
            f64::from(refused[0]),
        ]);
        rows.extend_from_slice(&d);
        if let Some(&next) = t.get(k + 1) {
            let h = next - tk;
            ctrl.do_step(tk, h)?;
            plant.do_step(tk, h)?;
        }
    }
    let mut params_vals = [0.0; REFERENCE_PARAMS.len()];
    ctrl.get_real(&pair.controller.vrs(&REFERENCE_PARAMS)?, &mut params_vals)?;
    let mut reference = [0i32; 1];
    ctrl.get_integer(&pair.controller.vrs(&["reference"])?, &mut reference)?;
    let mut controller_params: Vec<(String, f64)> = REFERENCE_PARAMS
        .iter()
        .zip(params_vals)
        .map(|(n, v)| ((*n).to_owned(), v))
        .collect();
    controller_params.push(("reference".to_owned(), f64::from(reference[0])));
    let data = (0..width)
        .map(|i| rows.iter().skip(i).step_by(width).copied().collect())
        .collect();
    Ok(Recorded {
        columns: Columns {
            names: recorded.into_iter().map(str::to_owned).collect(),
            data,
        },
        controller_params,
    })
}

/// One closed-loop run as the fmpy master's CSV has it (the columns of `writer.csv_columns`).
pub fn simulate(pair: &Pair, spec: &RunSpec) -> Result<Columns, String> {
    let all = record(pair, spec)?.columns;
    let mut names: Vec<&str> = vec!["time"];
    names.extend(MEASURED);
    names.extend([
        "theta_d",
        "psi_d",
        "e_theta",
        "e_psi",
        "Vp",
        "Vy",
        "s_theta",
        "s_psi",
        "d_theta",
        "d_psi",
        "saturated",
    ]);
    if spec.law == "srasmc" {
        names.extend(ESTIMATES);
        names.extend(["adapting", "refused_updates"]);
        if spec.controller.get("augmented_error") == Some(&Value::Boolean(true)) {
            names.extend(AUXILIARY);
        }
    }
    let data = names
        .iter()
        .map(|n| all.get(n).map(<[f64]>::to_vec).unwrap_or_default())
        .collect();
    Ok(Columns {
        names: names.into_iter().map(str::to_owned).collect(),
        data,
    })
}
