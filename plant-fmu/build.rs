//! Generates the variable table from modelDescription/Heli2DofPlant.xml, the single source of truth.

fn main() {
    fmi_md::build_script("Heli2DofPlant");
}
