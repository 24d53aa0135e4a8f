//! The scenario file (`python/heli2dof/spec/scenarios.toml`), read with the same merge rules as the Python
//! side (`python/heli2dof/spec/config.py`): defaults, then the scenario's own tables.

use std::collections::BTreeMap;
use toml::{Table, Value};

#[derive(Debug, Clone)]
pub struct RunSpec {
    pub scenario: String,
    pub law: String,
    pub step: f64,
    pub stop_time: f64,
    pub plant: BTreeMap<String, Value>,
    pub plant_scale: BTreeMap<String, f64>,
    pub controller: BTreeMap<String, Value>,
}

impl RunSpec {
    pub fn name(&self) -> String {
        format!("{}_{}", self.scenario, self.law)
    }
}

fn merge(base: &mut Table, over: &Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

fn table(t: &Table, key: &str) -> Table {
    t.get(key)
        .and_then(Value::as_table)
        .cloned()
        .unwrap_or_default()
}

fn number(v: &Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// The paper's main runs (no variants) for the chosen scenarios and laws.
pub fn runs(
    text: &str,
    scenarios: Option<&[String]>,
    laws: Option<&[String]>,
) -> Result<Vec<RunSpec>, String> {
    let data: Table = text.parse().map_err(|e| format!("scenario file: {e}"))?;
    let defaults = table(&data, "defaults");
    let all = table(&data, "scenario");
    let names: Vec<String> = match scenarios {
        Some(s) => s.to_vec(),
        None => all.keys().cloned().collect(),
    };
    let mut out = Vec::new();
    for name in names {
        let own = all
            .get(&name)
            .and_then(Value::as_table)
            .ok_or_else(|| format!("unknown scenario {name}"))?;
        let mut merged = defaults.clone();
        merge(&mut merged, own);
        let default_laws: Vec<String> = merged
            .get("laws")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(str::to_owned))
                    .collect()
            })
            .unwrap_or_else(|| vec!["srasmc".into(), "smc".into()]);
        for law in laws.map(<[String]>::to_vec).unwrap_or(default_laws) {
            out.push(RunSpec {
                scenario: name.clone(),
                law,
                step: merged.get("step").and_then(number).unwrap_or(1e-3),
                stop_time: merged.get("stop_time").and_then(number).unwrap_or(10.0),
                plant: table(&merged, "plant").into_iter().collect(),
                plant_scale: table(&merged, "plant_scale")
                    .into_iter()
                    .map(|(k, v)| {
                        number(&v)
                            .map(|x| (k.clone(), x))
                            .ok_or(format!("plant_scale.{k} is not a number"))
                    })
                    .collect::<Result<_, _>>()?,
                controller: table(&merged, "controller").into_iter().collect(),
            });
        }
    }
    Ok(out)
}
