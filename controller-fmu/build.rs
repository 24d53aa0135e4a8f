//! Generates the variable table from modelDescription/Heli2DofController.xml, the single source of truth.

fn main() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../modelDescription/Heli2DofController.xml"
    );
    println!("cargo::rerun-if-changed={path}");
    let generated = std::fs::read_to_string(path)
        .map_err(|e| format!("{path}: {e}"))
        .and_then(|src| fmi2_md::parse(&src))
        .and_then(|md| fmi2_md::rust_table(&md));
    match generated {
        Ok(code) => {
            let out = std::path::Path::new(&std::env::var("OUT_DIR").unwrap_or_default())
                .join("model_description.rs");
            if let Err(e) = std::fs::write(&out, code) {
                println!("cargo::error={}: {e}", out.display());
            }
        }
        Err(e) => println!("cargo::error={path}: {e}"),
    }
}
