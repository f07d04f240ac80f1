//! Settings declared once.
//!
//! Each method states its settings in one [`settings!`](crate::settings!) block: per field, its
//! type, default, help line and, where they apply, its unit, its valid range (a phrase and a
//! check) and the condition under which it has any effect. From that block come the typed
//! struct, the [`ParamSpec`](crate::method::ParamSpec) list that `aokit methods`, presets and the CLI read, parsing from
//! `name=value` pairs, the effective values that `compare`'s JSON records, and [`Default`].
//!
//! Parsing rejects a name the method does not declare, a value that does not parse or is out of
//! range, and a setting given explicitly where another setting makes it meaningless (for
//! example the disc hierarchy's `threshold` with `brute=true`): each error names the method and
//! the setting, so a typo or a forgotten mode never passes silently.

use crate::error::{Error, Result};
use std::path::PathBuf;

/// A value a setting can hold: parsed from the text a user wrote, shown as it is recorded.
pub trait Setting: Sized {
    /// Parses `text`, the value of setting `name`.
    fn parse_setting(name: &str, text: &str) -> Result<Self>;
    /// The value as `compare`'s JSON and `params()` record it (it parses back to itself).
    fn show(&self) -> String;
}

fn integer(name: &str, text: &str) -> Result<u64> {
    text.parse().map_err(|_| {
        Error::parameter(format!(
            "parameter '{name}': '{text}' is not a non-negative integer"
        ))
    })
}

impl Setting for u64 {
    fn parse_setting(name: &str, text: &str) -> Result<Self> {
        integer(name, text)
    }
    fn show(&self) -> String {
        self.to_string()
    }
}

impl Setting for u32 {
    fn parse_setting(name: &str, text: &str) -> Result<Self> {
        u32::try_from(integer(name, text)?)
            .map_err(|_| Error::parameter(format!("{name} is too large")))
    }
    fn show(&self) -> String {
        self.to_string()
    }
}

/// A float; `inf` (or `unbounded`) is accepted where a distance may be unbounded, NaN never.
impl Setting for f32 {
    fn parse_setting(name: &str, text: &str) -> Result<Self> {
        let v: f32 = if text.eq_ignore_ascii_case("unbounded") {
            f32::INFINITY
        } else {
            text.parse().map_err(|_| {
                Error::parameter(format!("parameter '{name}': '{text}' is not a number"))
            })?
        };
        if v.is_nan() {
            return Err(Error::parameter(format!("parameter '{name}' is NaN")));
        }
        Ok(v)
    }
    fn show(&self) -> String {
        self.to_string()
    }
}

impl Setting for bool {
    fn parse_setting(name: &str, text: &str) -> Result<Self> {
        match text {
            "true" => Ok(true),
            "false" => Ok(false),
            _ => Err(Error::parameter(format!(
                "parameter '{name}': '{text}' is not one of true, false"
            ))),
        }
    }
    fn show(&self) -> String {
        self.to_string()
    }
}

/// A file path; the empty text (the default of optional files) is none.
impl Setting for Option<PathBuf> {
    fn parse_setting(_name: &str, text: &str) -> Result<Self> {
        Ok((!text.is_empty()).then(|| PathBuf::from(text)))
    }
    fn show(&self) -> String {
        self.as_ref()
            .map_or(String::new(), |p| p.to_string_lossy().into_owned())
    }
}

/// The error for a value outside its range: `NAME must be PHRASE, got VALUE`.
pub fn out_of_range(name: &str, phrase: &str, value: &impl Setting) -> Error {
    Error::parameter(format!("{name} must be {phrase}, got {}", value.show()))
}

/// The error for a setting given where it has no effect.
pub fn without_effect(method: &str, name: &str, condition: &str) -> Error {
    Error::parameter(format!(
        "parameter '{name}' of method '{method}' has no effect unless {condition}: leave it out"
    ))
}

/// Declares a method's settings once; see the [module documentation](self).
///
/// ```
/// use aokit::method::Params;
///
/// aokit::settings! {
///     /// Settings of an estimator.
///     #[derive(Debug, Clone, Copy, PartialEq)]
///     pub struct EstimatorSettings for "estimator" {
///         samples: u32 = "256", "rays per receiver", unit "rays",
///             valid "in 1..=65536" if |v| (1..=65536).contains(v);
///         brute: bool = "false", "every triangle for every ray";
///         leaf: u32 = "4", "triangles per tree leaf", applies "brute=false" if |s| !s.brute;
///     }
/// }
///
/// let parse = |text: &str| EstimatorSettings::from_params(&Params::parse_list(text).unwrap());
/// assert_eq!(parse("samples=64").unwrap().samples, 64);
/// assert_eq!(EstimatorSettings::default().samples, 256);
/// assert_eq!(parse("samples=0").unwrap_err().message, "samples must be in 1..=65536, got 0");
/// assert!(parse("brute=true,leaf=2").unwrap_err().message.contains("no effect unless brute=false"));
/// assert!(parse("rays=8").is_err()); // not a setting of the estimator
/// assert_eq!(EstimatorSettings::PARAMS[0].unit, "rays");
/// ```
///
/// `valid PHRASE if |v| CHECK` rejects a value for which `CHECK` (on `&value`) is false with
/// "NAME must be PHRASE, got VALUE"; `applies CONDITION if |s| WHEN` rejects the setting when
/// it is given explicitly and `WHEN` (on the parsed settings) is false.
#[macro_export]
macro_rules! settings {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident for $method:literal {
            $(
                $(#[$fmeta:meta])*
                $field:ident : $ty:ty = $default:literal, $help:literal
                    $(, unit $unit:literal)?
                    $(, valid $valid:literal if |$v:ident| $check:expr)?
                    $(, applies $applies:literal if |$s:ident| $when:expr)?
                ;
            )*
        }
    ) => {
        $(#[$meta])*
        $vis struct $name {
            $(
                #[doc = $help]
                $(#[doc = concat!("\n\nUnit: ", $unit, ".")])?
                $(#[doc = concat!("\n\nValid: ", $valid, ".")])?
                #[doc = concat!("\n\nDefault: `", $default, "`.")]
                $(#[doc = concat!(" Has an effect only with ", $applies, ".")])?
                $(#[$fmeta])*
                pub $field: $ty,
            )*
        }

        impl $name {
            /// The method these settings belong to.
            #[allow(dead_code)]
            pub const METHOD: &'static str = $method;

            /// Every setting, for listings, presets and the command line.
            pub const PARAMS: &'static [$crate::method::ParamSpec] = &[
                $(
                    $crate::method::ParamSpec {
                        name: stringify!($field),
                        default: $default,
                        help: $help,
                        unit: $crate::settings!(@or $($unit)?),
                        valid: $crate::settings!(@or $($valid)?),
                        applies: $crate::settings!(@or $($applies)?),
                    },
                )*
            ];

            /// Parses `params` (defaults filled in), rejecting names the method does not
            /// declare, values out of range and settings without effect.
            pub fn from_params(params: &$crate::method::Params) -> $crate::Result<Self> {
                params.check_names($method, Self::PARAMS)?;
                let settings = $name {
                    $(
                        $field: {
                            let value: $ty = $crate::settings::Setting::parse_setting(
                                stringify!($field),
                                params.given(stringify!($field)).unwrap_or($default),
                            )?;
                            $(
                                #[allow(clippy::redundant_closure_call)]
                                let valid = (|$v: &$ty| $check)(&value);
                                if !valid {
                                    return Err($crate::settings::out_of_range(
                                        stringify!($field),
                                        $valid,
                                        &value,
                                    ));
                                }
                            )?
                            value
                        },
                    )*
                };
                $(
                    $(
                        #[allow(clippy::redundant_closure_call)]
                        let applies = (|$s: &$name| $when)(&settings);
                        if params.given(stringify!($field)).is_some() && !applies {
                            return Err($crate::settings::without_effect(
                                $method,
                                stringify!($field),
                                $applies,
                            ));
                        }
                    )?
                )*
                Ok(settings)
            }

            /// The effective value of every setting, by name (what `compare` records).
            pub fn to_params(&self) -> std::collections::BTreeMap<String, String> {
                std::collections::BTreeMap::from([
                    $(
                        (
                            stringify!($field).to_string(),
                            $crate::settings::Setting::show(&self.$field),
                        ),
                    )*
                ])
            }
        }

        impl Default for $name {
            fn default() -> Self {
                Self::from_params(&$crate::method::Params::new())
                    .expect("declared defaults are valid")
            }
        }
    };
    (@or $text:literal) => { $text };
    (@or) => { "" };
}

/// Declares an enum of named choices that a setting can hold, with its [`Setting`] parsing.
///
/// ```
/// use aokit::settings::Setting;
///
/// aokit::choices! {
///     /// How the passes combine.
///     pub enum Combine { Last = "last", Average = "average", Damped = "damped" }
/// }
///
/// assert_eq!(Combine::parse_setting("combine", "average").unwrap(), Combine::Average);
/// assert_eq!(Combine::Damped.show(), "damped");
/// assert!(Combine::parse_setting("combine", "sum").is_err());
/// ```
#[macro_export]
macro_rules! choices {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $text:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant, )+
        }

        impl $name {
            /// Every choice's name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$($text),+];

            /// The name a user writes.
            pub fn name(self) -> &'static str {
                match self {
                    $( $name::$variant => $text, )+
                }
            }
        }

        impl $crate::settings::Setting for $name {
            fn parse_setting(name: &str, text: &str) -> $crate::Result<Self> {
                match text {
                    $( $text => Ok($name::$variant), )+
                    _ => Err($crate::Error::parameter(format!(
                        "parameter '{name}': '{text}' is not one of {}",
                        Self::NAMES.join(", ")
                    ))),
                }
            }
            fn show(&self) -> String {
                self.name().to_string()
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use crate::method::Params;

    crate::choices! {
        /// A test choice.
        pub enum Form { Plain = "plain", Fancy = "fancy" }
    }

    crate::settings! {
        /// Settings of a test method.
        #[derive(Debug, Clone, PartialEq)]
        pub struct TestSettings for "test" {
            count: u32 = "4", "how many", unit "items", valid "in 1..=8" if |v| (1..=8).contains(v);
            scale: f32 = "inf", "how far", valid "positive" if |v| *v > 0.0;
            form: Form = "plain", "which form";
            exact: bool = "false", "exact mode";
            step: f32 = "0.5", "step of the inexact mode", applies "exact=false" if |s| !s.exact;
            file: Option<std::path::PathBuf> = "", "a file";
        }
    }

    #[test]
    fn defaults_come_from_the_declaration() {
        let s = TestSettings::default();
        assert_eq!(s.count, 4);
        assert_eq!(s.scale, f32::INFINITY);
        assert_eq!(s.form, Form::Plain);
        assert!(!s.exact);
        assert_eq!(s.file, None);
        assert_eq!(TestSettings::PARAMS.len(), 6);
        assert_eq!(TestSettings::PARAMS[0].unit, "items");
        assert_eq!(TestSettings::PARAMS[0].valid, "in 1..=8");
        assert_eq!(TestSettings::PARAMS[4].applies, "exact=false");
        // Shown values parse back to themselves.
        let shown = Params::from(s.to_params());
        assert_eq!(TestSettings::from_params(&shown).unwrap(), s);
        assert_eq!(shown.given("scale"), Some("inf"));
    }

    #[test]
    fn bad_values_and_names_are_refused_with_the_method_and_setting() {
        let err = |p: Params| TestSettings::from_params(&p).unwrap_err().message;
        assert_eq!(
            err(Params::new().with("count", 9)),
            "count must be in 1..=8, got 9"
        );
        assert_eq!(
            err(Params::new().with("scale", -1)),
            "scale must be positive, got -1"
        );
        assert!(err(Params::new().with("form", "odd")).contains("is not one of plain, fancy"));
        assert!(err(Params::new().with("exact", "yes")).contains("not one of true, false"));
        assert!(err(Params::new().with("scale", "NaN")).contains("NaN"));
        assert!(err(Params::new().with("count", "-1")).contains("non-negative integer"));
        assert!(err(Params::new().with("cuont", 1))
            .contains("unknown parameter 'cuont' for method 'test'"));
        // Given where it does nothing: refused; the same value as the default given in the
        // mode where it applies: fine.
        assert_eq!(
            err(Params::new().with("exact", true).with("step", 0.5)),
            "parameter 'step' of method 'test' has no effect unless exact=false: leave it out"
        );
        assert!(TestSettings::from_params(&Params::new().with("step", 0.25)).is_ok());
        let s = TestSettings::from_params(&Params::new().with("file", "a.hdr")).unwrap();
        assert_eq!(s.file.as_deref(), Some(std::path::Path::new("a.hdr")));
    }
}
