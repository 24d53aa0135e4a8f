//! The FMI 3.0 model description, generated from the FMI 2.0 source: the same variables, units,
//! types, log categories, experiment and dependencies, restated in FMI 3.0 terms.
//!
//! What FMI 3.0 adds is used where it serves the user: the matrices `X_i_j` (a complete row-major
//! grid of consecutive value references, such as `W_hat_1_1 .. W_hat_5_2`) become one array
//! variable `X` with its dimensions; Integer and Enumeration become Int32 and Enumeration
//! (Int64-backed); the event indicators are the variables described as "Event indicator k".
//! A scalar keeps its FMI 2.0 value reference; an array takes the reference of its first element
//! and spans the next ones, so one value table serves both standards.

use crate::{guid, Kind, ModelDescription};
use std::fmt::Write as _;

pub const TOKEN_PLACEHOLDER: &str = "@TOKEN@";

/// One FMI 3.0 variable over the shared value table.
#[derive(Debug, Clone, PartialEq)]
pub struct Var3 {
    pub name: String,
    pub vr: u32,
    /// The FMI 2.0 value references it spans: `vr .. vr + len`.
    pub len: u32,
    pub dims: Vec<u32>,
    pub kind: Kind,
    /// FMI 2.0 indices (1-based) of its elements.
    pub elements: Vec<usize>,
}

/// A ModelStructure entry: unknown (FMI 3.0 value reference) and its knowns with their kinds
/// (`None`: depends on everything, the attribute is absent).
pub type Dependencies = Vec<(u32, Option<Vec<(u32, String)>>)>;

#[derive(Debug, Clone)]
pub struct Fmi3 {
    pub xml: String,
    pub token: String,
    pub variables: Vec<Var3>,
    pub time_vr: u32,
    pub outputs: Dependencies,
    pub derivatives: Dependencies,
    pub initial_unknowns: Dependencies,
    pub event_indicators: Vec<u32>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `base`, `i`, `j` of a name `base_i_j`.
fn matrix_name(name: &str) -> Option<(&str, u32, u32)> {
    let (rest, j) = name.rsplit_once('_')?;
    let (base, i) = rest.rsplit_once('_')?;
    Some((base, i.parse().ok()?, j.parse().ok()?))
}

/// Group the FMI 2.0 variables into FMI 3.0 variables.
fn group(md: &ModelDescription) -> Vec<Var3> {
    let vars = &md.variables;
    let mut out = Vec::new();
    let mut k = 0;
    while let Some(v) = vars.get(k) {
        if let Some((base, 1, 1)) = matrix_name(&v.name) {
            // The longest run base_1_1, base_1_2, ... that forms a complete row-major grid.
            let run: Vec<(u32, u32)> = vars
                .iter()
                .skip(k)
                .map_while(|w| matrix_name(&w.name).filter(|(b, _, _)| *b == base))
                .map(|(_, i, j)| (i, j))
                .collect();
            let cols = run.iter().map(|(_, j)| *j).max().unwrap_or(1);
            let rows = run.iter().map(|(i, _)| *i).max().unwrap_or(1);
            let complete = run.len() as u32 == rows * cols
                && run
                    .iter()
                    .enumerate()
                    .all(|(n, (i, j))| (i - 1) * cols + (j - 1) == n as u32)
                && vars.iter().skip(k).take(run.len()).all(|w| {
                    w.kind == v.kind && w.causality == v.causality && w.variability == v.variability
                });
            if complete && run.len() > 1 {
                out.push(Var3 {
                    name: base.to_owned(),
                    vr: v.vr,
                    len: run.len() as u32,
                    dims: vec![rows, cols],
                    kind: v.kind,
                    elements: (k + 1..=k + run.len()).collect(),
                });
                k += run.len();
                continue;
            }
        }
        out.push(Var3 {
            name: v.name.clone(),
            vr: v.vr,
            len: 1,
            dims: vec![],
            kind: v.kind,
            elements: vec![k + 1],
        });
        k += 1;
    }
    out
}

struct Source<'a> {
    doc: roxmltree::Document<'a>,
}

impl Source<'_> {
    fn root(&self) -> roxmltree::Node<'_, '_> {
        self.doc.root_element()
    }

    fn child(&self, name: &str) -> Option<roxmltree::Node<'_, '_>> {
        self.root().children().find(|c| c.has_tag_name(name))
    }

    /// The source text of a top-level element, verbatim (units, log categories, experiment).
    fn verbatim(&self, text: &str, name: &str) -> String {
        self.child(name)
            .map(|n| text.get(n.range()).unwrap_or_default().to_owned())
            .unwrap_or_default()
    }
}

fn attrs(n: roxmltree::Node, names: &[&str]) -> String {
    names
        .iter()
        .filter_map(|a| n.attribute(*a).map(|v| format!(" {a}=\"{}\"", esc(v))))
        .collect()
}

/// FMI 3.0 value reference of the variable with FMI 2.0 index `index`.
fn vr3_of(vars3: &[Var3], index: usize) -> Option<u32> {
    vars3
        .iter()
        .find(|v| v.elements.contains(&index))
        .map(|v| v.vr)
}

/// Map an FMI 2.0 ModelStructure section (index-based) onto FMI 3.0 value references, merging
/// array elements: their dependencies are the union, a merged kind differs only if the elements'
/// kinds agree.
fn structure(src: &Source, vars3: &[Var3], section: &str) -> Result<Dependencies, String> {
    let mut out: Dependencies = Vec::new();
    let ms = match src.child("ModelStructure") {
        Some(ms) => ms,
        None => return Ok(out),
    };
    for u in ms
        .children()
        .filter(|c| c.has_tag_name(section))
        .flat_map(|s| s.children())
        .filter(|c| c.has_tag_name("Unknown"))
    {
        let index: usize = u
            .attribute("index")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("{section}: Unknown without an index"))?;
        let vr = vr3_of(vars3, index).ok_or_else(|| format!("{section}: no variable {index}"))?;
        let deps = match u.attribute("dependencies") {
            None => None,
            Some(d) => {
                let idx: Vec<usize> = d
                    .split_whitespace()
                    .map(|x| x.parse().map_err(|e| format!("{section} {index}: {e}")))
                    .collect::<Result<_, _>>()?;
                let kinds: Vec<String> = match u.attribute("dependenciesKind") {
                    Some(k) => k.split_whitespace().map(str::to_owned).collect(),
                    None => vec!["dependent".to_owned(); idx.len()],
                };
                if kinds.len() != idx.len() {
                    return Err(format!(
                        "{section} {index}: dependencies and dependenciesKind differ in length"
                    ));
                }
                let mut merged: Vec<(u32, String)> = Vec::new();
                for (i, kind) in idx.iter().zip(kinds) {
                    let k = vr3_of(vars3, *i)
                        .ok_or_else(|| format!("{section} {index}: no variable {i}"))?;
                    match merged.iter_mut().find(|(v, _)| *v == k) {
                        Some((_, old)) if *old != kind => *old = "dependent".into(),
                        Some(_) => {}
                        None => merged.push((k, kind)),
                    }
                }
                Some(merged)
            }
        };
        match out.iter_mut().find(|(v, _)| *v == vr) {
            None => out.push((vr, deps)),
            Some((_, existing)) => {
                // Another element of the same array: union of the dependencies.
                match (existing.as_mut(), deps) {
                    (Some(a), Some(b)) => {
                        for (k, kind) in b {
                            match a.iter_mut().find(|(v, _)| *v == k) {
                                Some((_, old)) if *old != kind => *old = "dependent".into(),
                                Some(_) => {}
                                None => a.push((k, kind)),
                            }
                        }
                        a.sort_by_key(|(v, _)| *v);
                    }
                    _ => *existing = None,
                }
            }
        }
    }
    Ok(out)
}

fn structure_xml(out: &mut String, tag: &str, deps: &Dependencies) {
    for (vr, d) in deps {
        match d {
            None => {
                let _ = writeln!(out, "    <{tag} valueReference=\"{vr}\"/>");
            }
            Some(d) => {
                let refs: Vec<String> = d.iter().map(|(v, _)| v.to_string()).collect();
                let kinds: Vec<&str> = d.iter().map(|(_, k)| k.as_str()).collect();
                let _ = writeln!(
                    out,
                    "    <{tag} valueReference=\"{vr}\" dependencies=\"{}\" dependenciesKind=\"{}\"/>",
                    refs.join(" "),
                    kinds.join(" ")
                );
            }
        }
    }
}

/// Generate the FMI 3.0 model description from the FMI 2.0 source (GUID placeholder or not).
pub fn generate(source: &str, md: &ModelDescription) -> Result<Fmi3, String> {
    let text = source;
    let doc = roxmltree::Document::parse(text).map_err(|e| e.to_string())?;
    let src = Source { doc };
    let root = src.root();
    let vars3 = group(md);
    let max_vr = md.variables.iter().map(|v| v.vr).max().unwrap_or(0);
    // The independent variable FMI 3.0 requires, at a reference no FMI 2.0 variable uses.
    let time_vr = (max_vr / 1000 + 1) * 1000;

    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        x,
        "<fmiModelDescription\n  fmiVersion=\"3.0\"\n  instantiationToken=\"{TOKEN_PLACEHOLDER}\"{}\n  variableNamingConvention=\"flat\">\n",
        attrs(
            root,
            &[
                "modelName",
                "description",
                "author",
                "version",
                "license",
                "generationTool",
                "generationDateAndTime"
            ]
        )
        .replace(" modelName", "\n  modelName")
    );
    let id = &md.model_identifier;
    let me = !md.states.is_empty();
    if me {
        let _ = writeln!(
            x,
            "  <ModelExchange\n    modelIdentifier=\"{id}\"\n    needsExecutionTool=\"false\"\n    canBeInstantiatedOnlyOncePerProcess=\"false\"\n    canGetAndSetFMUState=\"true\"\n    canSerializeFMUState=\"true\"\n    providesDirectionalDerivatives=\"true\"\n    providesAdjointDerivatives=\"true\"\n    providesPerElementDependencies=\"false\"\n    needsCompletedIntegratorStep=\"false\"\n    providesEvaluateDiscreteStates=\"true\"/>\n"
        );
    }
    let _ = writeln!(
        x,
        "  <CoSimulation\n    modelIdentifier=\"{id}\"\n    needsExecutionTool=\"false\"\n    canBeInstantiatedOnlyOncePerProcess=\"false\"\n    canGetAndSetFMUState=\"true\"\n    canSerializeFMUState=\"true\"\n    providesDirectionalDerivatives=\"true\"\n    providesAdjointDerivatives=\"true\"\n    providesPerElementDependencies=\"false\"\n    canHandleVariableCommunicationStepSize=\"true\"\n    maxOutputDerivativeOrder=\"0\"\n    providesIntermediateUpdate=\"false\"\n    mightReturnEarlyFromDoStep=\"false\"\n    canReturnEarlyAfterIntermediateUpdate=\"false\"\n    hasEventMode=\"false\"\n    providesEvaluateDiscreteStates=\"false\"/>\n"
    );
    let units = src.verbatim(text, "UnitDefinitions");
    if !units.is_empty() {
        let _ = writeln!(x, "  {units}\n");
    }
    // Types.
    let _ = writeln!(x, "  <TypeDefinitions>");
    for st in src
        .child("TypeDefinitions")
        .iter()
        .flat_map(|t| t.children())
        .filter(|c| c.has_tag_name("SimpleType"))
    {
        let name = st.attribute("name").unwrap_or_default();
        let el = match st.children().find(|c| c.is_element()) {
            Some(el) => el,
            None => continue,
        };
        match el.tag_name().name() {
            "Real" => {
                let _ = writeln!(
                    x,
                    "    <Float64Type name=\"{}\"{}/>",
                    esc(name),
                    attrs(
                        el,
                        &["quantity", "unit", "displayUnit", "min", "max", "nominal"]
                    )
                );
            }
            "Enumeration" => {
                let _ = writeln!(x, "    <EnumerationType name=\"{}\">", esc(name));
                for it in el.children().filter(|c| c.has_tag_name("Item")) {
                    let _ = writeln!(
                        x,
                        "      <Item{}/>",
                        attrs(it, &["name", "value", "description"])
                    );
                }
                let _ = writeln!(x, "    </EnumerationType>");
            }
            other => return Err(format!("type {name}: {other} is not translated to FMI 3.0")),
        }
    }
    let _ = writeln!(x, "  </TypeDefinitions>\n");
    for part in ["LogCategories", "DefaultExperiment"] {
        let v = src.verbatim(text, part);
        if !v.is_empty() {
            let _ = writeln!(x, "  {v}\n");
        }
    }
    // Variables.
    let _ = writeln!(x, "  <ModelVariables>");
    let _ = writeln!(
        x,
        "    <Float64 name=\"time\" valueReference=\"{time_vr}\" causality=\"independent\" variability=\"continuous\" description=\"Simulation time\" declaredType=\"Time\"/>"
    );
    let svs: Vec<roxmltree::Node> = src
        .child("ModelVariables")
        .iter()
        .flat_map(|m| m.children())
        .filter(|c| c.has_tag_name("ScalarVariable"))
        .collect();
    for v in &vars3 {
        let first = v
            .elements
            .first()
            .and_then(|i| svs.get(i - 1))
            .ok_or("variable table mismatch")?;
        let el = first
            .children()
            .find(|c| c.is_element())
            .ok_or("no type element")?;
        let (tag, type_attrs): (&str, &[&str]) = match v.kind {
            Kind::Real => (
                "Float64",
                &[
                    "declaredType",
                    "quantity",
                    "unit",
                    "displayUnit",
                    "min",
                    "max",
                    "nominal",
                ],
            ),
            Kind::Integer => ("Int32", &["declaredType", "quantity", "min", "max"]),
            Kind::Enumeration => ("Enumeration", &["declaredType", "quantity", "min", "max"]),
            Kind::Boolean => ("Boolean", &[]),
        };
        let mut description = first
            .attribute("description")
            .unwrap_or_default()
            .to_owned();
        let mut a = type_attrs.to_vec();
        if v.len > 1 {
            description = description.replace("[1,1]", "");
            // One nominal per array is all FMI 3.0 can say; the per-element nominals are what
            // fmi3GetNominalsOfContinuousStates returns.
            a.retain(|n| *n != "nominal");
        }
        let mut line = format!(
            "    <{tag} name=\"{}\" valueReference=\"{}\"{} description=\"{}\"{}",
            esc(&v.name),
            v.vr,
            attrs(*first, &["causality", "variability", "initial"]),
            esc(&description),
            attrs(el, &a)
        );
        if let Some(start) = el.attribute("start") {
            let _ = write!(line, " start=\"{}\"", esc(start));
        }
        if let Some(d) = el.attribute("derivative") {
            let i: usize = d
                .parse()
                .map_err(|e| format!("{}: derivative {d}: {e}", v.name))?;
            let of = vr3_of(&vars3, i)
                .ok_or_else(|| format!("{}: derivative of unknown {i}", v.name))?;
            let _ = write!(line, " derivative=\"{of}\"");
        }
        if v.dims.is_empty() {
            line.push_str("/>");
        } else {
            line.push('>');
            for d in &v.dims {
                let _ = write!(line, "<Dimension start=\"{d}\"/>");
            }
            let _ = write!(line, "</{tag}>");
        }
        let _ = writeln!(x, "{line}");
    }
    let _ = writeln!(x, "  </ModelVariables>\n");
    let outputs = structure(&src, &vars3, "Outputs")?;
    let derivatives = structure(&src, &vars3, "Derivatives")?;
    let initial_unknowns = structure(&src, &vars3, "InitialUnknowns")?;
    let event_indicators: Vec<u32> = md
        .variables
        .iter()
        .filter(|v| v.description.starts_with("Event indicator "))
        .map(|v| v.vr)
        .collect();
    if event_indicators.len() != md.number_of_event_indicators {
        return Err(format!(
            "numberOfEventIndicators = {} but {} variables are described as \"Event indicator k\"",
            md.number_of_event_indicators,
            event_indicators.len()
        ));
    }
    let _ = writeln!(x, "  <ModelStructure>");
    structure_xml(&mut x, "Output", &outputs);
    structure_xml(&mut x, "ContinuousStateDerivative", &derivatives);
    structure_xml(&mut x, "InitialUnknown", &initial_unknowns);
    structure_xml(
        &mut x,
        "EventIndicator",
        &event_indicators.iter().map(|z| (*z, None)).collect(),
    );
    let _ = writeln!(x, "  </ModelStructure>\n</fmiModelDescription>");
    let token = guid(&x);
    Ok(Fmi3 {
        xml: x.replace(TOKEN_PLACEHOLDER, &token),
        token,
        variables: vars3,
        time_vr,
        outputs,
        derivatives,
        initial_unknowns,
        event_indicators,
    })
}
