//! The model descriptions in `modelDescription/` are the single source of truth for variables.
//! This crate turns one into what the rest of the build needs: the GUID (a hash of the file, so
//! it changes whenever the interface does), the Rust variable table each FMU crate compiles in
//! (`build.rs`), the packaged XML, and `documentation/index.html`.
#![forbid(unsafe_code)]

use sha2::{Digest, Sha256};
use std::fmt::Write as _;

pub mod fmi3;

/// The source files carry this placeholder where the derived GUID goes.
pub const GUID_PLACEHOLDER: &str = "@GUID@";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Real,
    Integer,
    Boolean,
    Enumeration,
}

#[derive(Debug, Clone)]
pub struct Variable {
    pub index: usize,
    pub name: String,
    pub vr: u32,
    pub description: String,
    pub causality: String,
    pub variability: String,
    pub initial: Option<String>,
    pub kind: Kind,
    pub declared_type: Option<String>,
    pub start: Option<String>,
    pub unit: Option<String>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub nominal: Option<f64>,
    /// `derivative="i"`: this variable is the time derivative of variable `i` (1-based).
    pub derivative: Option<usize>,
}

#[derive(Debug, Clone)]
pub struct EnumItem {
    pub name: String,
    pub value: i64,
    pub description: String,
}

#[derive(Debug, Clone)]
pub struct SimpleType {
    pub name: String,
    pub unit: Option<String>,
    pub items: Vec<EnumItem>,
}

#[derive(Debug, Clone)]
pub struct ModelDescription {
    pub model_name: String,
    pub model_identifier: String,
    pub description: String,
    pub guid: String,
    pub variables: Vec<Variable>,
    pub types: Vec<SimpleType>,
    pub log_categories: Vec<(String, String)>,
    /// `(interface element, attribute, value)` of `<ModelExchange>` and `<CoSimulation>`.
    pub capabilities: Vec<(String, String, String)>,
    pub default_experiment: Vec<(String, String)>,
    pub number_of_event_indicators: usize,
    /// Value references of the continuous states and of their derivatives, in the order of
    /// `<ModelStructure><Derivatives>` (which is the order of the state vector).
    pub states: Vec<u32>,
    pub derivatives: Vec<u32>,
}

/// GUID of a model description source: the first 128 bits of its SHA-256, in registry form.
pub fn guid(source: &str) -> String {
    let d = Sha256::digest(source.as_bytes());
    let h: String = d.iter().take(16).map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        h.get(0..8).unwrap_or_default(),
        h.get(8..12).unwrap_or_default(),
        h.get(12..16).unwrap_or_default(),
        h.get(16..20).unwrap_or_default(),
        h.get(20..32).unwrap_or_default()
    )
}

/// Declare the platforms an FMU carries binaries for, in the model description's place for
/// tool-specific data: FMI 2.0 `VendorAnnotations` before `<ModelVariables>`, FMI 3.0
/// `Annotations` at the end. The GUID and token stay those of the source: the binaries' own.
pub fn with_platforms(xml: &str, fmi3: bool, platforms: &[&str]) -> Result<String, String> {
    let list: String = platforms
        .iter()
        .map(|p| format!("<Platform name=\"{}\"/>", esc(p)))
        .collect();
    let block = if fmi3 {
        format!(
            "  <Annotations>\n    <Annotation type=\"heli2dof-fmus\"><Platforms>{list}</Platforms></Annotation>\n  </Annotations>\n"
        )
    } else {
        format!(
            "  <VendorAnnotations>\n    <Tool name=\"heli2dof-fmus\"><Platforms>{list}</Platforms></Tool>\n  </VendorAnnotations>\n"
        )
    };
    let at = if fmi3 {
        xml.rfind("</fmiModelDescription>")
    } else {
        xml.find("  <ModelVariables>")
    }
    .ok_or("the model description has no <ModelVariables> or end tag")?;
    Ok(format!("{}{block}{}", &xml[..at], &xml[at..]))
}

/// The modelDescription.xml that goes into the FMU: the source with its GUID filled in.
pub fn rendered(source: &str) -> Result<String, String> {
    if source.matches(GUID_PLACEHOLDER).count() != 1 {
        return Err(format!(
            "the model description must contain {GUID_PLACEHOLDER} exactly once"
        ));
    }
    Ok(source.replace(GUID_PLACEHOLDER, &guid(source)))
}

fn attr(n: roxmltree::Node, name: &str) -> Option<String> {
    n.attribute(name).map(str::to_owned)
}

fn num(n: roxmltree::Node, name: &str) -> Result<Option<f64>, String> {
    n.attribute(name)
        .map(|s| {
            s.parse::<f64>()
                .map_err(|e| format!("attribute {name}={s:?}: {e}"))
        })
        .transpose()
}

/// Parse a source description (with the GUID placeholder).
pub fn parse(source: &str) -> Result<ModelDescription, String> {
    parse_rendered(&rendered(source)?)
}

/// Parse a packaged modelDescription.xml (GUID filled in).
pub fn parse_rendered(text: &str) -> Result<ModelDescription, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| e.to_string())?;
    let root = doc.root_element();
    let child = |name: &str| root.children().find(|c| c.has_tag_name(name));
    let cs = child("CoSimulation").ok_or("no <CoSimulation> element")?;
    let me = child("ModelExchange");
    let mut types = Vec::new();
    for st in child("TypeDefinitions")
        .iter()
        .flat_map(|t| t.children())
        .filter(|c| c.has_tag_name("SimpleType"))
    {
        let mut items = Vec::new();
        let mut unit = None;
        for el in st.children().filter(|c| c.is_element()) {
            unit = unit.or_else(|| attr(el, "unit"));
            for it in el.children().filter(|c| c.has_tag_name("Item")) {
                items.push(EnumItem {
                    name: attr(it, "name").unwrap_or_default(),
                    value: it
                        .attribute("value")
                        .and_then(|v| v.parse().ok())
                        .ok_or("Item without an integer value")?,
                    description: attr(it, "description").unwrap_or_default(),
                });
            }
        }
        types.push(SimpleType {
            name: attr(st, "name").unwrap_or_default(),
            unit,
            items,
        });
    }
    let mut variables = Vec::new();
    for (i, sv) in child("ModelVariables")
        .ok_or("no <ModelVariables>")?
        .children()
        .filter(|c| c.has_tag_name("ScalarVariable"))
        .enumerate()
    {
        let el = sv
            .children()
            .find(|c| c.is_element())
            .ok_or("ScalarVariable without a type element")?;
        let kind = match el.tag_name().name() {
            "Real" => Kind::Real,
            "Integer" => Kind::Integer,
            "Boolean" => Kind::Boolean,
            "Enumeration" => Kind::Enumeration,
            other => return Err(format!("unsupported variable type {other}")),
        };
        let declared_type = attr(el, "declaredType");
        let ty = declared_type
            .as_ref()
            .and_then(|d| types.iter().find(|t| &t.name == d));
        let (mut min, mut max) = (num(el, "min")?, num(el, "max")?);
        if let Some(t) = ty.filter(|t| !t.items.is_empty()) {
            min = min.or(t.items.iter().map(|i| i.value).min().map(|v| v as f64));
            max = max.or(t.items.iter().map(|i| i.value).max().map(|v| v as f64));
        }
        let name = attr(sv, "name").ok_or("ScalarVariable without a name")?;
        variables.push(Variable {
            index: i + 1,
            vr: sv
                .attribute("valueReference")
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| format!("{name}: no valid valueReference"))?,
            description: attr(sv, "description").unwrap_or_default(),
            causality: attr(sv, "causality").unwrap_or_else(|| "local".into()),
            variability: attr(sv, "variability").unwrap_or_else(|| "continuous".into()),
            initial: attr(sv, "initial"),
            kind,
            unit: attr(el, "unit").or_else(|| ty.and_then(|t| t.unit.clone())),
            declared_type,
            start: attr(el, "start"),
            min,
            max,
            nominal: num(el, "nominal")?,
            derivative: num(el, "derivative")?.map(|d| d as usize),
            name,
        });
    }
    for (i, v) in variables.iter().enumerate() {
        if v.vr as usize != i {
            return Err(format!(
                "{}: value references must be 0..n in document order (expected {i}, got {})",
                v.name, v.vr
            ));
        }
    }
    let mut states = Vec::new();
    let mut derivatives = Vec::new();
    let structure = child("ModelStructure").ok_or("no <ModelStructure>")?;
    for u in structure
        .children()
        .filter(|c| c.has_tag_name("Derivatives"))
        .flat_map(|d| d.children())
        .filter(|c| c.has_tag_name("Unknown"))
    {
        let index: usize = u
            .attribute("index")
            .and_then(|v| v.parse().ok())
            .ok_or("Derivatives/Unknown without an index")?;
        let d = variables
            .get(index.wrapping_sub(1))
            .ok_or_else(|| format!("Derivatives/Unknown index {index} is not a variable"))?;
        let of = d
            .derivative
            .and_then(|i| variables.get(i.wrapping_sub(1)))
            .ok_or_else(|| {
                format!(
                    "{}: listed as a derivative without a valid derivative=",
                    d.name
                )
            })?;
        states.push(of.vr);
        derivatives.push(d.vr);
    }
    if let Some(v) = variables
        .iter()
        .find(|v| v.derivative.is_some() && !derivatives.contains(&v.vr))
    {
        return Err(format!(
            "{} has derivative= but is not in <ModelStructure><Derivatives>",
            v.name
        ));
    }
    if me.is_some() == states.is_empty() {
        return Err("a <ModelExchange> element and continuous states go together".into());
    }
    let pairs = |n: Option<roxmltree::Node>| {
        n.map(|n| {
            n.attributes()
                .map(|a| (a.name().to_owned(), a.value().to_owned()))
                .collect()
        })
        .unwrap_or_default()
    };
    Ok(ModelDescription {
        model_name: attr(root, "modelName").unwrap_or_default(),
        model_identifier: attr(cs, "modelIdentifier").ok_or("no modelIdentifier")?,
        description: attr(root, "description").unwrap_or_default(),
        guid: attr(root, "guid").unwrap_or_default(),
        variables,
        log_categories: child("LogCategories")
            .iter()
            .flat_map(|l| l.children())
            .filter(|c| c.has_tag_name("Category"))
            .map(|c| {
                (
                    attr(c, "name").unwrap_or_default(),
                    attr(c, "description").unwrap_or_default(),
                )
            })
            .collect(),
        capabilities: [me, Some(cs)]
            .into_iter()
            .flatten()
            .flat_map(|n| {
                let el = n.tag_name().name().to_owned();
                n.attributes()
                    .map(move |a| (el.clone(), a.name().to_owned(), a.value().to_owned()))
            })
            .collect(),
        default_experiment: pairs(child("DefaultExperiment")),
        number_of_event_indicators: root
            .attribute("numberOfEventIndicators")
            .map(|v| {
                v.parse::<usize>()
                    .map_err(|e| format!("numberOfEventIndicators: {e}"))
            })
            .transpose()?
            .unwrap_or(0),
        states,
        derivatives,
        types,
    })
}

/// The whole job of an FMU crate's `build.rs`: read `modelDescription/<id>.xml` (relative to the
/// crate) and write the generated variable table to `$OUT_DIR/model_description.rs`. Errors are
/// reported to cargo as build errors.
pub fn build_script(model_identifier: &str) {
    let dir = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default();
    let path = format!("{dir}/../modelDescription/{model_identifier}.xml");
    println!("cargo:rerun-if-changed={path}");
    let generated = std::fs::read_to_string(&path)
        .map_err(|e| format!("{path}: {e}"))
        .and_then(|src| {
            let md = parse(&src)?;
            let f3 = fmi3::generate(&src, &md)?;
            Ok(rust_table(&md, &f3)? + &fmi3_table(&f3)?)
        });
    let out = std::path::Path::new(&std::env::var("OUT_DIR").unwrap_or_default())
        .join("model_description.rs");
    match generated
        .and_then(|code| std::fs::write(&out, code).map_err(|e| format!("{}: {e}", out.display())))
    {
        Ok(()) => {}
        // cargo shows a failed build script's stderr; `cargo::error` would need cargo 1.84.
        Err(e) => {
            eprintln!("error: {path}: {e}");
            std::process::exit(1);
        }
    }
}

fn rust_f64(v: f64) -> String {
    if v == f64::INFINITY {
        "f64::INFINITY".into()
    } else if v == f64::NEG_INFINITY {
        "f64::NEG_INFINITY".into()
    } else {
        format!("{v:?}_f64")
    }
}

/// The start value as an f64 (Integer/Enumeration/Boolean values are exact in f64).
pub fn start_f64(v: &Variable) -> Result<Option<f64>, String> {
    v.start
        .as_ref()
        .map(|s| match s.as_str() {
            "true" => Ok(1.0),
            "false" => Ok(0.0),
            s => s
                .parse::<f64>()
                .map_err(|e| format!("{}: start {s:?}: {e}", v.name)),
        })
        .transpose()
}

/// Rust source of the variable table that `fmi-export` consumes (written by the FMU crates'
/// build scripts into OUT_DIR).
pub fn rust_table(md: &ModelDescription, f3: &fmi3::Fmi3) -> Result<String, String> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// Generated from modelDescription/{}.xml by fmi-md. Do not edit.",
        md.model_identifier
    );
    let _ = writeln!(
        s,
        "pub const MODEL_IDENTIFIER: &str = {:?};",
        md.model_identifier
    );
    let _ = writeln!(s, "pub const GUID: &str = {:?};", md.guid);
    let cats: Vec<String> = md
        .log_categories
        .iter()
        .map(|(n, _)| format!("{n:?}"))
        .collect();
    let _ = writeln!(
        s,
        "pub const LOG_CATEGORIES: &[&str] = &[{}];",
        cats.join(", ")
    );
    let _ = writeln!(s, "pub const VARIABLES: &[fmi_export::VarInfo] = &[");
    for v in &md.variables {
        let ty = match v.kind {
            Kind::Real => "Real",
            Kind::Integer | Kind::Enumeration => "Integer",
            Kind::Boolean => "Boolean",
        };
        let caus = match v.causality.as_str() {
            "parameter" => "Parameter",
            "calculatedParameter" => "CalculatedParameter",
            "input" => "Input",
            "output" => "Output",
            "local" => "Local",
            "independent" => "Independent",
            other => return Err(format!("{}: causality {other}", v.name)),
        };
        let var = match v.variability.as_str() {
            "constant" => "Constant",
            "fixed" => "Fixed",
            "tunable" => "Tunable",
            "discrete" => "Discrete",
            "continuous" => "Continuous",
            other => return Err(format!("{}: variability {other}", v.name)),
        };
        let start = start_f64(v)?;
        let len3 = f3
            .variables
            .iter()
            .find(|x| x.vr == v.vr)
            .map_or(0, |x| x.len);
        let ty3 = match v.kind {
            Kind::Real => "Float64",
            Kind::Integer => "Int32",
            Kind::Enumeration => "Enumeration",
            Kind::Boolean => "Boolean",
        };
        // Computed on demand: the state derivatives that are not states themselves, and the
        // event indicators (FmuModel::calculate_derived).
        let lazy = (v.derivative.is_some() && !md.states.contains(&v.vr))
            || v.description.starts_with("Event indicator ");
        let _ = writeln!(
            s,
            "    fmi_export::VarInfo {{ name: {:?}, vr: {}, ty: fmi_export::VarType::{ty}, causality: fmi_export::Causality::{caus}, variability: fmi_export::Variability::{var}, start: {}, min: {}, max: {}, lo: {}, hi: {}, settable_in: fmi_export::settable_mask(fmi_export::Causality::{caus}, fmi_export::Variability::{var}), nominal: {}, len3: {len3}, ty3: fmi_export::VarType3::{ty3}, lazy: {lazy}, fast: fmi_export::fast_flags(fmi_export::VarType::{ty}, fmi_export::Causality::{caus}, fmi_export::Variability::{var}, {lazy}, {len3}, fmi_export::VarType3::{ty3}) }},",
            v.name,
            v.vr,
            start.map_or("None".to_owned(), |x| format!("Some({})", rust_f64(x))),
            rust_f64(v.min.unwrap_or(f64::NEG_INFINITY)),
            rust_f64(v.max.unwrap_or(f64::INFINITY)),
            rust_f64(v.min.unwrap_or(f64::MIN).max(f64::MIN)),
            rust_f64(v.max.unwrap_or(f64::MAX).min(f64::MAX)),
            rust_f64(v.nominal.unwrap_or(1.0)),
        );
    }
    let _ = writeln!(s, "];");
    let list = |v: &[u32]| v.iter().map(u32::to_string).collect::<Vec<_>>().join(", ");
    let _ = writeln!(s, "pub const STATES: &[u32] = &[{}];", list(&md.states));
    let _ = writeln!(
        s,
        "pub const DERIVATIVES: &[u32] = &[{}];",
        list(&md.derivatives)
    );
    let _ = writeln!(
        s,
        "pub const EVENT_INDICATORS: usize = {};",
        md.number_of_event_indicators
    );
    let _ = writeln!(
        s,
        "/// Value references by variable name.\n#[allow(dead_code)]\npub mod vr {{"
    );
    for v in &md.variables {
        let _ = writeln!(
            s,
            "    pub const {}: u32 = {};",
            v.name.to_uppercase(),
            v.vr
        );
    }
    let _ = writeln!(s, "}}");
    Ok(s)
}

fn dependency_kind(k: &str) -> Result<u8, String> {
    // fmi3DependencyKind.
    Ok(match k {
        "independent" => 0,
        "constant" => 1,
        "fixed" => 2,
        "tunable" => 3,
        "discrete" => 4,
        "dependent" => 5,
        other => return Err(format!("unknown dependenciesKind {other}")),
    })
}

/// Rust source of the FMI 3.0 tables: the instantiation token, the variables over the value
/// table, the independent variable, and the dependencies (for fmi3GetVariableDependencies).
pub fn fmi3_table(f: &fmi3::Fmi3) -> Result<String, String> {
    let mut s = String::new();
    let _ = writeln!(s, "pub const INSTANTIATION_TOKEN: &str = {:?};", f.token);
    let _ = writeln!(s, "pub const TIME_VR3: u32 = {};", f.time_vr);
    let _ = writeln!(s, "pub const VARIABLES3: &[fmi_export::Var3] = &[");
    for v in &f.variables {
        let ty = match v.kind {
            Kind::Real => "Float64",
            Kind::Integer => "Int32",
            Kind::Enumeration => "Enumeration",
            Kind::Boolean => "Boolean",
        };
        let _ = writeln!(
            s,
            "    fmi_export::Var3 {{ name: {:?}, vr: {}, len: {}, ty: fmi_export::VarType3::{ty} }},",
            v.name, v.vr, v.len
        );
    }
    let _ = writeln!(s, "];");
    let _ = writeln!(
        s,
        "pub const DEPENDENCIES3: &[fmi_export::Dependency3] = &["
    );
    for (vr, deps) in f
        .outputs
        .iter()
        .chain(f.derivatives.iter())
        .chain(f.initial_unknowns.iter())
    {
        let knowns = match deps {
            None => "None".to_owned(),
            Some(d) => {
                let items: Result<Vec<String>, String> = d
                    .iter()
                    .map(|(k, kind)| Ok(format!("({k}, {})", dependency_kind(kind)?)))
                    .collect();
                format!("Some(&[{}])", items?.join(", "))
            }
        };
        let _ = writeln!(
            s,
            "    fmi_export::Dependency3 {{ unknown: {vr}, knowns: {knowns} }},"
        );
    }
    let _ = writeln!(s, "];");
    Ok(s)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `documentation/index.html`: the model's equations (an HTML fragment kept beside the XML),
/// the variable table with units and start values, capabilities and the default experiment.
/// `fmi3`: the generated FMI 3.0 description for the FMI 3.0 package, whose page names its token
/// and the arrays that stand for the `X_i_j` variables of the table.
pub fn documentation_html(
    md: &ModelDescription,
    equations_html: &str,
    fmi3: Option<&fmi3::Fmi3>,
    platforms: &[&str],
) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{id}</title>\n<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}}table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:2px 6px;text-align:left;vertical-align:top}}code,pre{{background:#f4f4f4}}</style></head><body>\n<h1>{id}</h1>\n<p>{desc}</p>\n<p>{ident}. FMI {version} {interfaces}.</p>\n<p>Platforms (binaries inside): {platform}.</p>\n",
        id = esc(&md.model_identifier),
        desc = esc(&md.description),
        ident = match fmi3 {
            None => format!("GUID <code>{}</code>", esc(&md.guid)),
            Some(f) => format!("instantiationToken <code>{}</code>", esc(&f.token)),
        },
        version = if fmi3.is_some() { "3.0" } else { "2.0" },
        platform = platforms
            .iter()
            .map(|p| format!("<code>{}</code>", esc(p)))
            .collect::<Vec<_>>()
            .join(", "),
        interfaces = if md.states.is_empty() {
            "Co-Simulation"
        } else {
            "Co-Simulation and Model Exchange"
        }
    );
    if let Some(f) = fmi3 {
        let arrays: Vec<String> = f
            .variables
            .iter()
            .filter(|v| v.len > 1)
            .map(|v| {
                let dims: Vec<String> = v.dims.iter().map(u32::to_string).collect();
                format!(
                    "<code>{}</code> ({}, row-major)",
                    esc(&v.name),
                    dims.join("x")
                )
            })
            .collect();
        if !arrays.is_empty() {
            let _ = writeln!(
                h,
                "<p>In FMI 3.0 the variables <code>X_i_j</code> below are the elements of the arrays {}; the independent variable is <code>time</code>.</p>",
                arrays.join(", ")
            );
        }
    }
    h.push_str("<h2>Equations</h2>\n");
    h.push_str(equations_html);
    h.push_str("\n<h2>Variables</h2>\n<table><tr><th>#</th><th>name</th><th>vr</th><th>causality</th><th>variability</th><th>type</th><th>unit</th><th>start</th><th>min</th><th>max</th><th>description</th></tr>\n");
    for v in &md.variables {
        let ty = match (&v.kind, &v.declared_type) {
            (Kind::Enumeration, Some(t)) => {
                let items = md.types.iter().find(|x| &x.name == t).map(|x| {
                    x.items
                        .iter()
                        .map(|i| format!("{}={}", i.value, esc(&i.name)))
                        .collect::<Vec<_>>()
                        .join(", ")
                });
                format!("Enumeration {} ({})", esc(t), items.unwrap_or_default())
            }
            (k, _) => format!("{k:?}"),
        };
        let f = |x: Option<f64>| x.map(|x| x.to_string()).unwrap_or_default();
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            v.index,
            esc(&v.name),
            v.vr,
            esc(&v.causality),
            esc(&v.variability),
            ty,
            esc(v.unit.as_deref().unwrap_or("")),
            esc(v.start.as_deref().unwrap_or("")),
            if v.kind == Kind::Enumeration {
                String::new()
            } else {
                f(v.min)
            },
            if v.kind == Kind::Enumeration {
                String::new()
            } else {
                f(v.max)
            },
            esc(&v.description)
        );
    }
    h.push_str("</table>\n<h2>Capabilities</h2>\n<ul>\n");
    for (el, k, v) in &md.capabilities {
        let _ = writeln!(
            h,
            "<li>{}: <code>{}</code> = {}</li>",
            esc(el),
            esc(k),
            esc(v)
        );
    }
    h.push_str("</ul>\n<h2>Default experiment</h2>\n<ul>\n");
    for (k, v) in &md.default_experiment {
        let _ = writeln!(h, "<li><code>{}</code> = {}</li>", esc(k), esc(v));
    }
    h.push_str("</ul>\n<h2>Log categories</h2>\n<ul>\n");
    for (k, v) in &md.log_categories {
        let _ = writeln!(h, "<li><code>{}</code>: {}</li>", esc(k), esc(v));
    }
    h.push_str("</ul>\n</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../modelDescription");

    fn load(id: &str) -> (String, ModelDescription) {
        let src = std::fs::read_to_string(format!("{DIR}/{id}.xml")).unwrap();
        let md = parse(&src).unwrap();
        (src, md)
    }

    #[test]
    fn guid_is_a_hash_of_the_source() {
        let (src, md) = load("Heli2DofPlant");
        assert_eq!(md.guid, guid(&src));
        assert_ne!(guid(&src), guid(&src.replace("1.075", "1.0750")));
        assert_eq!(md.guid.len(), 38);
    }

    #[test]
    fn both_descriptions_parse_with_dense_value_references() {
        for id in ["Heli2DofPlant", "Heli2DofController"] {
            let (_, md) = load(id);
            assert_eq!(md.model_identifier, id);
            assert!(
                md.variables.iter().all(|v| !v.description.is_empty()),
                "{id}: every variable has a description"
            );
            assert!(
                md.variables
                    .iter()
                    .filter(|v| v.kind == Kind::Real)
                    .all(|v| v.unit.is_some()
                        || v.name.starts_with("W_hat")
                        || v.name.starts_with("der_W_hat")
                        || v.name.starts_with("Gamma")),
                "{id}: every physical Real has a unit"
            );
            rust_table(
                &md,
                &fmi3::generate(
                    &std::fs::read_to_string(format!("{DIR}/{id}.xml")).unwrap(),
                    &md,
                )
                .unwrap(),
            )
            .unwrap();
        }
    }

    #[test]
    fn enumeration_range_comes_from_its_type() {
        let (_, md) = load("Heli2DofController");
        let r = md.variables.iter().find(|v| v.name == "reference").unwrap();
        assert_eq!((r.min, r.max), (Some(1.0), Some(4.0)));
    }

    #[test]
    fn placeholder_required_once() {
        assert!(rendered("<a/>").is_err());
        assert!(rendered("@GUID@ @GUID@").is_err());
    }
}

#[cfg(test)]
mod fmi3_tests {
    use super::*;

    const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../modelDescription");

    #[test]
    fn fmi3_description_groups_matrices_and_keeps_references() {
        let src = std::fs::read_to_string(format!("{DIR}/Heli2DofController.xml")).unwrap();
        let md = parse(&src).unwrap();
        let f = fmi3::generate(&src, &md).unwrap();
        let w = f.variables.iter().find(|v| v.name == "W_hat").unwrap();
        assert_eq!((w.vr, w.len, w.dims.clone()), (51, 10, vec![5, 2]));
        let g = f.variables.iter().find(|v| v.name == "g_hat").unwrap();
        assert_eq!((g.vr, g.len, g.dims.clone()), (61, 4, vec![2, 2]));
        assert!(f
            .variables
            .iter()
            .any(|v| v.name == "der_W_hat" && v.len == 10));
        // Gamma1_1..5 are not a matrix: they stay scalars.
        assert!(f
            .variables
            .iter()
            .any(|v| v.name == "Gamma1_3" && v.len == 1));
        assert_eq!(f.event_indicators.len(), 4);
        assert!(f
            .xml
            .contains("<Dimension start=\"5\"/><Dimension start=\"2\"/>"));
        assert!(f
            .xml
            .contains(&format!("instantiationToken=\"{}\"", f.token)));
        // Every derivative names its state by FMI 3.0 value reference.
        assert!(f.xml.contains("name=\"der_W_hat\" valueReference=\"72\""));
        assert!(f.xml.contains("derivative=\"51\""));
        roxmltree::Document::parse(&f.xml).unwrap();
        fmi3_table(&f).unwrap();
        let plant = std::fs::read_to_string(format!("{DIR}/Heli2DofPlant.xml")).unwrap();
        let pm = parse(&plant).unwrap();
        let pf = fmi3::generate(&plant, &pm).unwrap();
        assert_eq!(pf.variables.len(), pm.variables.len());
        assert_ne!(pf.token, f.token);
    }
}
