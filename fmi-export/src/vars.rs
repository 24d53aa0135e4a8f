//! The variable table (generated from the model description) and the value store.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    Real,
    /// Integer and Enumeration (both travel through fmi2Get/SetInteger).
    Integer,
    Boolean,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

/// One `ScalarVariable`. Value references are dense (`vr` = position), so the table is indexed
/// by value reference directly.
#[derive(Debug, Clone, Copy)]
pub struct VarInfo {
    pub name: &'static str,
    pub vr: u32,
    pub ty: VarType,
    pub causality: Causality,
    pub variability: Variability,
    pub start: Option<f64>,
    /// Inclusive bounds (Enumerations: the item range); infinite when absent.
    pub min: f64,
    pub max: f64,
    /// The same bounds clipped to the finite numbers, so that `lo <= x && x <= hi` alone also
    /// refuses NaN and the infinities: the setters' whole check of a value in two comparisons.
    pub lo: f64,
    pub hi: f64,
    /// States (bits of `State`) in which fmi2Set* may write it: [`settable_mask`].
    pub settable_in: u32,
    /// The declared nominal (1 when absent): Model Exchange hosts scale tolerances by it.
    pub nominal: f64,
    /// FMI 3.0: the number of slots of the FMI 3.0 variable whose value reference this is (1 for
    /// a scalar, the element count for an array), 0 for the other elements of an array.
    pub len3: u32,
    pub ty3: VarType3,
    /// Computed on demand by [`crate::FmuModel::calculate_derived`] (state derivatives and event
    /// indicators), so that a co-simulation step does not pay for them.
    pub lazy: bool,
    /// What the Real getters' and setters' success path asks of a variable, as bits
    /// ([`fast_flags`]), so that it asks with one mask test.
    pub fast: u32,
}

/// [`VarInfo::fast`]: the states in which a Real may be set (bits of `State`, none for the
/// other types), and these bits above them.
pub mod fast {
    /// A Parameter (setting it refreshes what the model derives from parameters).
    pub const PARAMETER: u32 = 1 << 16;
    /// A Real that is not lazy: it can be read without computing anything more.
    pub const PLAIN_REAL: u32 = 1 << 17;
    /// A Real.
    pub const REAL: u32 = 1 << 18;
    /// An FMI 3.0 scalar Float64 (its slot is its value reference).
    pub const SCALAR_FLOAT64: u32 = 1 << 19;
}

/// The bits of [`VarInfo::fast`], computed at compile time in the generated table.
pub const fn fast_flags(
    ty: VarType,
    causality: Causality,
    variability: Variability,
    lazy: bool,
    len3: u32,
    ty3: VarType3,
) -> u32 {
    let real = matches!(ty, VarType::Real);
    let mut f = 0;
    if real {
        f |= settable_mask(causality, variability) | fast::REAL;
        if !lazy {
            f |= fast::PLAIN_REAL;
        }
    }
    if matches!(causality, Causality::Parameter) {
        f |= fast::PARAMETER;
    }
    if len3 == 1 && matches!(ty3, VarType3::Float64) {
        f |= fast::SCALAR_FLOAT64;
    }
    f
}

/// Where fmi2SetXXX may write a variable (FMI 2.0 sections 3.2.3 and 4.2.4): inputs in
/// Instantiated, InitializationMode, StepComplete, EventMode and (continuous inputs)
/// ContinuousTimeMode; tunable parameters there too except in ContinuousTimeMode, where a
/// change would be an unannounced event; fixed parameters only before the end of
/// initialization; everything else never. A const fn, so the table carries the answer.
pub const fn settable_mask(causality: Causality, variability: Variability) -> u32 {
    use crate::state::State::{
        ContinuousTimeMode, EventMode, InitializationMode, Instantiated, StepComplete,
    };
    let before_init = Instantiated.bit() | InitializationMode.bit();
    let at_events = StepComplete.bit() | EventMode.bit();
    match (causality, variability) {
        (_, Variability::Constant) => 0,
        (Causality::Input, Variability::Continuous) => {
            before_init | at_events | ContinuousTimeMode.bit()
        }
        (Causality::Input, _) | (Causality::Parameter, Variability::Tunable) => {
            before_init | at_events
        }
        (Causality::Parameter, Variability::Fixed) => before_init,
        _ => 0,
    }
}

/// All variable values, indexed by value reference. Each vector spans every reference; only the
/// slots of the variable's own type are meaningful. Tiny (tens of entries), so simplicity wins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Values {
    pub real: Vec<f64>,
    pub int: Vec<i32>,
    pub boolean: Vec<bool>,
}

impl Values {
    /// Start values from the table; variables without a start are 0 / false.
    pub fn from_start(vars: &[VarInfo]) -> Self {
        let s = |v: &VarInfo| v.start.unwrap_or(0.0);
        Self {
            real: vars.iter().map(s).collect(),
            int: vars.iter().map(|v| s(v) as i32).collect(),
            boolean: vars.iter().map(|v| s(v) != 0.0).collect(),
        }
    }

    pub fn r(&self, vr: u32) -> f64 {
        self.real.get(vr as usize).copied().unwrap_or(0.0)
    }

    pub fn i(&self, vr: u32) -> i32 {
        self.int.get(vr as usize).copied().unwrap_or(0)
    }

    pub fn b(&self, vr: u32) -> bool {
        self.boolean.get(vr as usize).copied().unwrap_or(false)
    }

    /// The reals of `N` consecutive references from `first` in one bounds check (zeros if the
    /// block is not in the table, as `r` gives 0 for an unknown reference).
    #[inline]
    pub fn block<const N: usize>(&self, first: u32) -> [f64; N] {
        let first = first as usize;
        self.real
            .get(first..first.saturating_add(N))
            .and_then(|s| <[f64; N]>::try_from(s).ok())
            .unwrap_or([0.0; N])
    }

    /// Write `N` consecutive reals from `first` (nothing if the block is not in the table).
    #[inline]
    pub fn set_block<const N: usize>(&mut self, first: u32, x: [f64; N]) {
        let first = first as usize;
        if let Some(s) = self.real.get_mut(first..first.saturating_add(N)) {
            s.copy_from_slice(&x);
        }
    }

    pub fn set_r(&mut self, vr: u32, v: f64) {
        if let Some(x) = self.real.get_mut(vr as usize) {
            *x = v;
        }
    }

    pub fn set_i(&mut self, vr: u32, v: i32) {
        if let Some(x) = self.int.get_mut(vr as usize) {
            *x = v;
        }
    }

    pub fn set_b(&mut self, vr: u32, v: bool) {
        if let Some(x) = self.boolean.get_mut(vr as usize) {
            *x = v;
        }
    }

    /// Whether this store fits the table and holds only finite reals (checked on deserialize).
    pub fn is_consistent_with(&self, vars: &[VarInfo]) -> bool {
        self.real.len() == vars.len()
            && self.int.len() == vars.len()
            && self.boolean.len() == vars.len()
            && self.real.iter().all(|x| x.is_finite())
    }
}

/// The FMI 3.0 types the models use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType3 {
    Float64,
    Int32,
    /// Int64-backed in FMI 3.0 (fmi3Get/SetInt64), Integer slots in the value table.
    Enumeration,
    Boolean,
}

/// One FMI 3.0 variable: a scalar, or an array spanning the value-table slots `vr .. vr + len`
/// in row-major order.
#[derive(Debug, Clone, Copy)]
pub struct Var3 {
    pub name: &'static str,
    pub vr: u32,
    pub len: u32,
    pub ty: VarType3,
}

/// One ModelStructure entry in FMI 3.0 terms: the knowns of `unknown` with their
/// `fmi3DependencyKind`s, or `None` when it may depend on every known.
#[derive(Debug, Clone, Copy)]
pub struct Dependency3 {
    pub unknown: u32,
    pub knowns: Option<&'static [(u32, u8)]>,
}

/// What is inconsistent in a generated table: `fast` against the fields it is computed from,
/// `lo`/`hi` against the declared bounds, a reference out of its place. Empty when all is well
/// (each FMU crate's tests hold its own table to it).
pub fn table_errors(vars: &[VarInfo]) -> Vec<String> {
    let mut errors = Vec::new();
    for (i, v) in vars.iter().enumerate() {
        let real = v.ty == VarType::Real;
        let want_states = if real { v.settable_in } else { 0 };
        let checks = [
            ("position", v.vr as usize == i),
            ("REAL", (v.fast & fast::REAL != 0) == real),
            (
                "PLAIN_REAL",
                (v.fast & fast::PLAIN_REAL != 0) == (real && !v.lazy),
            ),
            (
                "PARAMETER",
                (v.fast & fast::PARAMETER != 0) == (v.causality == Causality::Parameter),
            ),
            (
                "SCALAR_FLOAT64",
                (v.fast & fast::SCALAR_FLOAT64 != 0) == (v.len3 == 1 && v.ty3 == VarType3::Float64),
            ),
            ("states", v.fast & 0xffff == want_states),
            ("lo", v.lo == v.min.max(f64::MIN) && v.lo.is_finite()),
            ("hi", v.hi == v.max.min(f64::MAX) && v.hi.is_finite()),
        ];
        for (what, ok) in checks {
            if !ok {
                errors.push(format!("{} (vr {}): {what}", v.name, v.vr));
            }
        }
    }
    errors
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values() -> Values {
        Values {
            real: vec![1.0, 2.0, 3.0, 4.0],
            int: vec![0; 4],
            boolean: vec![false; 4],
        }
    }

    #[test]
    fn a_block_reads_and_writes_consecutive_reals() {
        let mut v = values();
        assert_eq!(v.block::<2>(1), [2.0, 3.0]);
        v.set_block(2, [30.0, 40.0]);
        assert_eq!(v.real, [1.0, 2.0, 30.0, 40.0]);
    }

    #[test]
    fn a_block_outside_the_table_reads_zeros_and_writes_nothing() {
        let mut v = values();
        assert_eq!(v.block::<2>(3), [0.0, 0.0]);
        assert_eq!(v.block::<1>(u32::MAX), [0.0]);
        v.set_block(3, [9.0, 9.0]);
        v.set_block(u32::MAX, [9.0]);
        assert_eq!(v, values());
    }

    #[test]
    fn the_table_check_finds_a_wrong_entry() {
        let (ty, caus, var) = (VarType::Real, Causality::Input, Variability::Continuous);
        let good = VarInfo {
            name: "u",
            vr: 0,
            ty,
            causality: caus,
            variability: var,
            start: Some(0.0),
            min: f64::NEG_INFINITY,
            max: 24.0,
            lo: f64::MIN,
            hi: 24.0,
            settable_in: settable_mask(caus, var),
            nominal: 1.0,
            len3: 1,
            ty3: VarType3::Float64,
            lazy: false,
            fast: fast_flags(ty, caus, var, false, 1, VarType3::Float64),
        };
        assert!(table_errors(&[good]).is_empty());
        let infinite_lo = VarInfo {
            lo: f64::NEG_INFINITY,
            ..good
        };
        assert_eq!(table_errors(&[infinite_lo]), ["u (vr 0): lo"]);
        let lazy = VarInfo { lazy: true, ..good };
        assert_eq!(table_errors(&[lazy]), ["u (vr 0): PLAIN_REAL"]);
        let misplaced = VarInfo { vr: 3, ..good };
        assert_eq!(table_errors(&[misplaced]), ["u (vr 3): position"]);
    }

    #[test]
    fn fast_flags_mark_what_the_success_paths_ask() {
        use crate::state::State;
        let input = fast_flags(
            VarType::Real,
            Causality::Input,
            Variability::Continuous,
            false,
            1,
            VarType3::Float64,
        );
        assert_ne!(input & State::StepComplete.bit(), 0);
        assert_ne!(input & fast::PLAIN_REAL, 0);
        assert_ne!(input & fast::SCALAR_FLOAT64, 0);
        assert_eq!(input & fast::PARAMETER, 0);
        let derivative = fast_flags(
            VarType::Real,
            Causality::Local,
            Variability::Continuous,
            true,
            1,
            VarType3::Float64,
        );
        assert_eq!(derivative & (fast::PLAIN_REAL | 0xffff), 0);
        assert_ne!(derivative & fast::REAL, 0);
        // An Integer parameter is settable, but never through the Real setters' fast path.
        let integer = fast_flags(
            VarType::Integer,
            Causality::Parameter,
            Variability::Fixed,
            false,
            1,
            VarType3::Int32,
        );
        assert_eq!(integer & (0xffff | fast::REAL | fast::SCALAR_FLOAT64), 0);
        assert_ne!(integer & fast::PARAMETER, 0);
    }
}
