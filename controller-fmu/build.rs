//! Generates the variable table from modelDescription/Heli2DofController.xml, the single source of truth.

fn main() {
    fmi2_md::build_script("Heli2DofController");
}
