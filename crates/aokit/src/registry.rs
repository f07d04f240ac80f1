//! Name → method: the one place that knows every method.

use crate::error::{Error, Result};
use crate::method::{AoMethod, MethodInfo, Params};
use crate::methods;

struct Entry {
    info: fn() -> &'static MethodInfo,
    create: fn(&Params) -> Result<Box<dyn AoMethod>>,
}

const ENTRIES: &[Entry] = &[
    Entry {
        info: || &methods::reference::INFO,
        create: |p| Ok(Box::new(methods::reference::ReferenceAo::from_params(p)?)),
    },
    Entry {
        info: || &methods::discs::INFO,
        create: |p| Ok(Box::new(methods::discs::DiscAo::from_params(p)?)),
    },
    Entry {
        info: || &methods::fields::INFO,
        create: |p| Ok(Box::new(methods::fields::FieldsAo::from_params(p)?)),
    },
    Entry {
        info: || &methods::grid::INFO,
        create: |p| Ok(Box::new(methods::grid::GridAo::from_params(p)?)),
    },
    Entry {
        info: || &methods::gtao::INFO,
        create: |p| Ok(Box::new(methods::gtao::GtaoAo::from_params(p)?)),
    },
    Entry {
        info: || &methods::hemiraster::INFO,
        create: |p| Ok(Box::new(methods::hemiraster::HemiRasterAo::from_params(p)?)),
    },
    Entry {
        info: || &methods::lightsphere::INFO,
        create: |p| {
            Ok(Box::new(methods::lightsphere::LightSphereAo::from_params(
                p,
            )?))
        },
    },
    Entry {
        info: || &methods::screen::INFO,
        create: |p| Ok(Box::new(methods::screen::ScreenAo::from_params(p)?)),
    },
];

/// Every registered method's description, in registry order.
pub fn methods() -> Vec<&'static MethodInfo> {
    ENTRIES.iter().map(|e| (e.info)()).collect()
}

/// The description of method `name`, or an error listing the known ones.
pub fn info(name: &str) -> Result<&'static MethodInfo> {
    methods()
        .into_iter()
        .find(|m| m.name == name)
        .ok_or_else(|| {
            let known: Vec<_> = methods().iter().map(|m| m.name).collect();
            Error::parameter(format!(
                "unknown method '{name}' (known: {})",
                known.join(", ")
            ))
        })
}

/// Builds method `name` with `params`, rejecting unknown names and parameters.
pub fn create(name: &str, params: &Params) -> Result<Box<dyn AoMethod>> {
    let info = info(name)?;
    let entry = ENTRIES
        .iter()
        .find(|e| (e.info)().name == name)
        .expect("info() found it");
    params.check_names(info.name, info.params)?;
    (entry.create)(params)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_builds() {
        for info in methods() {
            assert!(!info.presets.is_empty(), "{} has no presets", info.name);
            for p in info.presets {
                let params = info.preset(p.name).unwrap();
                assert!(
                    create(info.name, &params).is_ok(),
                    "{} {}",
                    info.name,
                    p.name
                );
            }
        }
        let e = methods()[0].preset("nope").err().unwrap();
        assert!(e.message.contains("unknown preset 'nope'"), "{}", e.message);
    }

    #[test]
    fn unknown_names_and_parameters_are_rejected() {
        assert!(create("nope", &Params::new())
            .err()
            .unwrap()
            .message
            .contains("unknown method 'nope'"));
        let e = create("reference", &Params::new().with("sampels", 4))
            .err()
            .unwrap();
        assert!(
            e.message.contains("unknown parameter 'sampels'"),
            "{}",
            e.message
        );
        let e = create("reference", &Params::new().with("samples", "many"))
            .err()
            .unwrap();
        assert!(
            e.message.contains("not a non-negative integer"),
            "{}",
            e.message
        );
        let e = create("reference", &Params::new().with("samples", 0))
            .err()
            .unwrap();
        assert!(
            e.message.contains("samples must be in 1..="),
            "{}",
            e.message
        );
        let e = create("reference", &Params::new().with("samples", 1u64 << 30))
            .err()
            .unwrap();
        assert!(
            e.message.contains("samples must be in 1..="),
            "{}",
            e.message
        );
        let e = create("reference", &Params::new().with("max_distance", -1))
            .err()
            .unwrap();
        assert!(
            e.message.contains("max_distance must be positive"),
            "{}",
            e.message
        );
        assert!(create("reference", &Params::new().with("samples", 16)).is_ok());
    }
}
