//! `heli2dof_native`: the native study engine for Python. An `Engine` loads the two FMUs once;
//! `run_chunk` runs a list of closed-loop runs through them (the runner's own FMI 2.0 host, no
//! Python per step, and without the GIL) and returns one row of metrics per run. A run that
//! fails is a row with its status and message, never an exception that loses the chunk. `simulate` runs one closed loop and
//! returns every signal the fmpy master records (`cosim.simulate`), bit for bit the same. A
//! `Replay` holds the windows of a lab's record and runs them through the plant alone, one
//! parameter set per window, as an identification's residuals need (`heli_cosim::replay`).
#![forbid(unsafe_code)]

use heli_cosim::replay::{self, Window};
use heli_cosim::scenario::RunSpec;
use heli_cosim::study::{self, METRICS};
use heli_cosim::{Pair, fmu::Fmu};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};
use std::collections::BTreeMap;
use std::path::PathBuf;
use toml::Value;

/// Recorded signals by name, in the fmpy master's order.
type Signals = Vec<(String, Vec<f64>)>;

/// The two FMUs, imported once per process and instantiated per run.
#[pyclass(module = "heli2dof_native")]
struct Engine {
    pair: Pair,
}

fn value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    // bool before int: Python's bool is an int.
    if v.is_instance_of::<PyBool>() {
        Ok(Value::Boolean(v.extract()?))
    } else if v.is_instance_of::<PyInt>() {
        Ok(Value::Integer(v.extract()?))
    } else if v.is_instance_of::<PyFloat>() {
        Ok(Value::Float(v.extract()?))
    } else if v.is_instance_of::<PyString>() {
        Ok(Value::String(v.extract()?))
    } else {
        Err(PyTypeError::new_err(format!(
            "{key}: expected a number, a bool or a string, got {}",
            v.get_type().name()?
        )))
    }
}

fn table(run: &Bound<'_, PyDict>, key: &str) -> PyResult<BTreeMap<String, Value>> {
    let mut out = BTreeMap::new();
    if let Some(t) = run.get_item(key)? {
        let t = t
            .cast::<PyDict>()
            .map_err(|_| PyTypeError::new_err(format!("run.{key} must be a dict")))?;
        for (k, v) in t.iter() {
            let k: String = k.extract()?;
            out.insert(k.clone(), value(&format!("{key}.{k}"), &v)?);
        }
    }
    Ok(out)
}

fn number(run: &Bound<'_, PyDict>, key: &str) -> PyResult<f64> {
    run.get_item(key)?
        .ok_or_else(|| PyValueError::new_err(format!("run has no {key:?}")))?
        .extract()
}

/// A run as Python describes it: `law`, `step`, `stop_time`, and the `plant`, `plant_scale`
/// and `controller` tables of a scenario run.
fn spec(run: &Bound<'_, PyAny>) -> PyResult<RunSpec> {
    let run = run
        .cast::<PyDict>()
        .map_err(|_| PyTypeError::new_err("each run must be a dict"))?;
    let law: String = run
        .get_item("law")?
        .ok_or_else(|| PyValueError::new_err("run has no \"law\""))?
        .extract()?;
    let plant_scale = table(run, "plant_scale")?
        .into_iter()
        .map(|(k, v)| match v {
            Value::Float(x) => Ok((k, x)),
            Value::Integer(i) => Ok((k, i as f64)),
            other => Err(PyTypeError::new_err(format!(
                "plant_scale.{k}: expected a number, got {other}"
            ))),
        })
        .collect::<PyResult<_>>()?;
    Ok(RunSpec {
        scenario: String::new(),
        law,
        step: number(run, "step")?,
        stop_time: number(run, "stop_time")?,
        plant: table(run, "plant")?,
        plant_scale,
        controller: table(run, "controller")?,
    })
}

#[pymethods]
impl Engine {
    #[new]
    fn new(plant: PathBuf, controller: PathBuf) -> PyResult<Self> {
        let load = |p: &PathBuf| Fmu::load(p).map_err(PyValueError::new_err);
        Ok(Self {
            pair: Pair {
                plant: load(&plant)?,
                controller: load(&controller)?,
            },
        })
    }

    /// Run every run of `runs` (a list of dicts) and return one `(status, message, metrics)`
    /// per run, `metrics` in the order of `METRICS`; the RMS above 10 Hz only with `hf` (NaN
    /// otherwise: it costs about 15 % of a run). Malformed runs raise before any runs.
    #[pyo3(signature = (runs, hf = false))]
    fn run_chunk(
        &self,
        py: Python<'_>,
        runs: &Bound<'_, PyAny>,
        hf: bool,
    ) -> PyResult<Vec<(String, String, Vec<f64>)>> {
        let specs: Vec<RunSpec> = runs
            .try_iter()?
            .map(|r| spec(&r?))
            .collect::<PyResult<_>>()?;
        let pair = &self.pair;
        // Without the GIL while the runs go: they touch no Python object, and a Dask worker's
        // event loop (its heartbeats, the next task's arrival) or any other thread runs meanwhile.
        Ok(py.detach(|| {
            specs
                .iter()
                .map(|s| {
                    let o = study::run(pair, s, hf);
                    (
                        o.status.label().to_owned(),
                        o.status.message().to_owned(),
                        o.metrics.to_vec(),
                    )
                })
                .collect()
        }))
    }

    /// One run (a dict as for `run_chunk`): `(columns, controller_params)`, the columns a dict
    /// of name -> list of floats in the fmpy master's order. A failed FMU call raises
    /// `RuntimeError` with the FMU's message.
    fn simulate(
        &self,
        py: Python<'_>,
        run: &Bound<'_, PyAny>,
    ) -> PyResult<(Signals, Vec<(String, f64)>)> {
        let s = spec(run)?;
        let pair = &self.pair;
        let r = py
            .detach(|| heli_cosim::record(pair, &s))
            .map_err(pyo3::exceptions::PyRuntimeError::new_err)?;
        let cols = r.columns.names.into_iter().zip(r.columns.data).collect();
        Ok((cols, r.controller_params))
    }
}

/// The plant FMU and the windows of a record (times, Vp, Vy), kept on the Rust side so that
/// each evaluation passes only the parameters.
#[pyclass(module = "heli2dof_native")]
struct Replay {
    plant: Fmu,
    windows: Vec<Window>,
}

/// Window tuple as Python gives it: (times, Vp, Vy).
type WindowData = (Vec<f64>, Vec<f64>, Vec<f64>);
/// A replay's outcome: (message, theta, psi), the message empty on success.
type Replayed = (String, Vec<f64>, Vec<f64>);

#[pymethods]
impl Replay {
    #[new]
    fn new(plant: PathBuf, windows: Vec<WindowData>) -> PyResult<Self> {
        Ok(Self {
            plant: Fmu::load(&plant).map_err(PyValueError::new_err)?,
            windows: windows
                .into_iter()
                .map(|(time, vp, vy)| Window { time, vp, vy })
                .collect(),
        })
    }

    /// How many windows it holds.
    fn __len__(&self) -> usize {
        self.windows.len()
    }

    /// Run each `(window, values)` of `jobs` (a window's index and a dict of plant names to
    /// numbers: one window may run with several value sets, as a Jacobian's columns do) and
    /// return `(message, theta, psi)` per job: the message empty on success, the FMU's message
    /// (and no angles) when it refused the values or failed on the way.
    fn run(&self, py: Python<'_>, jobs: &Bound<'_, PyAny>) -> PyResult<Vec<Replayed>> {
        let jobs: Vec<(usize, BTreeMap<String, Value>)> = jobs
            .try_iter()?
            .map(|j| {
                let j = j?;
                let (i, d): (usize, Bound<'_, PyAny>) = j.extract()?;
                if i >= self.windows.len() {
                    return Err(PyValueError::new_err(format!(
                        "window {i}: there are {} windows",
                        self.windows.len()
                    )));
                }
                let d = d
                    .cast::<PyDict>()
                    .map_err(|_| PyTypeError::new_err("each value set must be a dict"))?;
                let vals = d
                    .iter()
                    .map(|(k, v)| {
                        let k: String = k.extract()?;
                        let v = value(&k, &v)?;
                        Ok((k, v))
                    })
                    .collect::<PyResult<_>>()?;
                Ok((i, vals))
            })
            .collect::<PyResult<_>>()?;
        let (plant, windows) = (&self.plant, &self.windows);
        Ok(py.detach(|| {
            jobs.iter()
                .map(|(i, vals)| {
                    let r = windows
                        .get(*i)
                        .ok_or_else(|| format!("window {i} out of range"))
                        .and_then(|w| replay::replay(plant, vals, w));
                    match r {
                        Ok(a) => (String::new(), a.theta, a.psi),
                        Err(e) => (e, Vec::new(), Vec::new()),
                    }
                })
                .collect()
        }))
    }
}

#[pymodule]
fn heli2dof_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Engine>()?;
    m.add_class::<Replay>()?;
    m.add("METRICS", METRICS.to_vec())?;
    m.add("BOUND_ANGLE", study::BOUND_ANGLE)?;
    Ok(())
}
