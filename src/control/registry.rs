//! The controller registry: one list in `control/mod.rs` (one line per kind, written
//! `module::Variant(SpecType)`) from which `controllers!` generates
//!
//! - `pub mod module;` for each kind,
//! - the spec enum [`ControllerSpec`](super::ControllerSpec) (serde, internally tagged by
//!   `kind`, kebab-case of the variant name; each spec type keeps its own
//!   `deny_unknown_fields`),
//! - `ControllerSpec::KINDS`, `kind()`, `validate()`, `requires()`, `build()`,
//!   `example()` and a `From<SpecType>` per kind,
//!
//! all by dispatching to the spec type's [`ControllerKind`] impl, which the controller's
//! own file carries next to the law (its registration block). The kind string is
//! checked at compile time against the variant name, so the file and the list cannot
//! disagree; `tests/registry.rs` checks that every registration block is listed.

use serde::de::DeserializeOwned;

use super::{Command, ControlContext, ControlError, Controller, Measurement, Requirements, Tick};
use crate::error::ParamError;

/// A registered controller kind: the spec type of one `kind = "..."` and how it becomes a
/// controller. Implemented in the controller's file (its registration block).
pub trait ControllerKind: DeserializeOwned + Clone + Send + Sync + 'static {
    /// The `kind` string as written in files; the kebab-case of the registry variant
    /// (`ZTorque` -> `"z-torque"`, checked at compile time).
    const KIND: &'static str;
    /// A minimal valid body of a controller table of this kind, without the `kind` line
    /// (TOML; empty when every field has a default). Used by `ControllerSpec::example`
    /// and the registry tests.
    const EXAMPLE: &'static str;
    /// The controller this spec builds.
    type Controller: Controller + 'static;
    /// Checks the spec's values; the error key is the field name (dotted for sub-tables).
    fn validate(&self) -> Result<(), ParamError>;
    /// Signals the controller needs from the scenario (checked before the run).
    fn requires(&self) -> Requirements;
    /// Builds the controller, reported as `name`.
    fn build(self, name: &str) -> Self::Controller;
}

/// A control law as the state it builds from its spec at reset; [`Law`] makes it a
/// [`Controller`] (name, spec, reset, and zero torque before the first reset).
pub trait Design: Send + Sized {
    /// The spec the law is built from.
    type Spec: Send;
    /// The state for a fresh run on `ctx`; `name` is the controller's, for errors.
    fn design(spec: &Self::Spec, ctx: &ControlContext, name: &str) -> Result<Self, ControlError>;
    /// The command for the interval [t_k, t_k + Ts).
    fn update(&mut self, spec: &Self::Spec, tick: Tick, y: &Measurement) -> Command;
}

/// A [`Design`] as a [`Controller`]: the state is rebuilt at every [`Controller::reset`].
pub struct Law<D: Design> {
    name: String,
    spec: D::Spec,
    state: Option<D>,
}

impl<D: Design> Law<D> {
    /// The controller `name` for `spec`; the design is fixed at [`Controller::reset`].
    pub fn new(name: &str, spec: D::Spec) -> Self {
        Self { name: name.to_string(), spec, state: None }
    }
    /// The state of the design (after reset).
    pub fn state(&self) -> Option<&D> {
        self.state.as_ref()
    }
}

impl<D: Design> std::fmt::Debug for Law<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Law").field("name", &self.name).field("ready", &self.state.is_some()).finish()
    }
}

impl<D: Design> Controller for Law<D> {
    fn name(&self) -> &str {
        &self.name
    }
    fn reset(&mut self, ctx: &ControlContext) -> Result<(), ControlError> {
        self.state = Some(D::design(&self.spec, ctx, &self.name)?);
        Ok(())
    }
    fn update(&mut self, tick: Tick, y: &Measurement) -> Command {
        match self.state.as_mut() {
            Some(st) => st.update(&self.spec, tick, y),
            None => Command::torque(0.0),
        }
    }
}

/// True when `kind` is the kebab-case of the identifier `variant` as serde's
/// `rename_all = "kebab-case"` writes it (`DOskil` -> `d-oskil`): a `-` before every
/// upper-case letter but the first, everything lower-case.
pub(crate) const fn is_kebab_of(variant: &str, kind: &str) -> bool {
    let (v, k) = (variant.as_bytes(), kind.as_bytes());
    let (mut i, mut j) = (0, 0);
    while i < v.len() {
        let c = v[i];
        if c.is_ascii_uppercase() && i > 0 {
            if j >= k.len() || k[j] != b'-' {
                return false;
            }
            j += 1;
        }
        if j >= k.len() || k[j] != c.to_ascii_lowercase() {
            return false;
        }
        i += 1;
        j += 1;
    }
    j == k.len()
}

/// Generates the controller modules, [`ControllerSpec`](super::ControllerSpec) and its
/// dispatch from one list of `module::Variant(SpecType)` lines (each with its doc
/// comment). Invoked once, in `control/mod.rs`.
macro_rules! controllers {
    ($( $(#[$doc:meta])* $module:ident :: $variant:ident ( $spec:ident ) ),+ $(,)?) => {
        $( pub mod $module; )+

        /// Controller specification as written in a controller file or a scenario's
        /// `[controller]` table: `kind = "..."` selects the variant (the registry list in
        /// `control/mod.rs`).
        #[derive(Debug, Clone, PartialEq, serde::Deserialize)]
        #[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
        pub enum ControllerSpec {
            $( $(#[$doc])* $variant($module::$spec), )+
        }

        $(
            const _: () = assert!(
                $crate::control::registry::is_kebab_of(
                    stringify!($variant),
                    <$module::$spec as $crate::control::registry::ControllerKind>::KIND,
                ),
                concat!(
                    "ControllerKind::KIND of ",
                    stringify!($module::$spec),
                    " must be the kebab-case of the registry variant ",
                    stringify!($variant)
                )
            );

            impl From<$module::$spec> for ControllerSpec {
                fn from(spec: $module::$spec) -> Self {
                    ControllerSpec::$variant(spec)
                }
            }
        )+

        impl ControllerSpec {
            /// The kinds known, as written in files, in registry order.
            pub const KINDS: &'static [&'static str] =
                &[$( <$module::$spec as $crate::control::registry::ControllerKind>::KIND ),+];

            /// The `kind` string of this spec.
            pub fn kind(&self) -> &'static str {
                match self {
                    $( ControllerSpec::$variant(_) =>
                        <$module::$spec as $crate::control::registry::ControllerKind>::KIND, )+
                }
            }

            /// Checks the spec's values; the error key is the field name.
            pub fn validate(&self) -> Result<(), $crate::error::ParamError> {
                match self {
                    $( ControllerSpec::$variant(s) =>
                        $crate::control::registry::ControllerKind::validate(s), )+
                }
            }

            /// Signals this controller needs.
            pub fn requires(&self) -> $crate::control::Requirements {
                match self {
                    $( ControllerSpec::$variant(s) =>
                        $crate::control::registry::ControllerKind::requires(s), )+
                }
            }

            /// Builds the controller. `name` is how it is reported.
            pub fn build(&self, name: &str) -> Box<dyn $crate::control::Controller> {
                match self {
                    $( ControllerSpec::$variant(s) =>
                        Box::new($crate::control::registry::ControllerKind::build(s.clone(), name)), )+
                }
            }

            /// A minimal valid controller table of `kind` as TOML text (`kind = "..."` and
            /// the kind's `EXAMPLE` body); None for an unknown kind.
            pub fn example(kind: &str) -> Option<String> {
                $(
                    if kind == <$module::$spec as $crate::control::registry::ControllerKind>::KIND {
                        let body = <$module::$spec as $crate::control::registry::ControllerKind>::EXAMPLE;
                        return Some(format!("kind = \"{kind}\"\n{body}"));
                    }
                )+
                None
            }
        }
    };
}
pub(crate) use controllers;

/// A registration block in one line, for a spec type with an inherent `validate` and a
/// controller with `new(name, spec)`:
/// `register!(MySpec => MyLaw, "my-law", "example body", |spec| requirements);`
/// expands to the `impl ControllerKind for MySpec` of the recipe in `control/mod.rs`.
macro_rules! register {
    ($spec:ty => $ctrl:ty, $kind:literal, $example:literal, |$s:pat_param| $requires:expr) => {
        impl $crate::control::ControllerKind for $spec {
            const KIND: &'static str = $kind;
            const EXAMPLE: &'static str = $example;
            type Controller = $ctrl;
            fn validate(&self) -> Result<(), $crate::error::ParamError> {
                <$spec>::validate(self)
            }
            fn requires(&self) -> $crate::control::Requirements {
                let $s = self;
                $requires
            }
            fn build(self, name: &str) -> $ctrl {
                <$ctrl>::new(name, self)
            }
        }
    };
}
pub(crate) use register;

#[cfg(test)]
mod tests {
    use super::is_kebab_of;

    #[test]
    fn kebab_case_matches_serde_rename_all() {
        assert!(is_kebab_of("OpenLoop", "open-loop"));
        assert!(is_kebab_of("DOskil", "d-oskil"));
        assert!(is_kebab_of("Mpc", "mpc"));
        assert!(!is_kebab_of("OpenLoop", "openloop"));
        assert!(!is_kebab_of("OpenLoop", "open-loo"));
        assert!(!is_kebab_of("OpenLoop", "open-loops"));
        assert!(!is_kebab_of("Pid", "pid-"));
        assert!(!is_kebab_of("ZTorque", "z_torque"));
    }
}
