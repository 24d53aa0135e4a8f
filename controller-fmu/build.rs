//! Generates the variable table from modelDescription/Heli2DofController.xml, the single source of truth.

fn main() {
    fmi_md::build_script("Heli2DofController");
}
