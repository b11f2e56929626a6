//! Airframes by preset name or from a TOML file.

use std::path::Path;

use aloft_shared::airframe::{self, Airframe};

use crate::error::{Error, Result};

/// An airframe with the name it was found by.
#[derive(Clone, Debug)]
pub struct NamedAirframe {
    /// Preset name or file path.
    pub name: String,
    /// The parameters (validated).
    pub airframe: Airframe,
}

/// Whether a name is one of the built-in presets.
pub fn is_preset(name: &str) -> bool {
    airframe::preset(name).is_some()
}

/// Resolves `--airframe NAME|FILE`: a preset name, else a TOML file.
pub fn resolve(spec: &str) -> Result<NamedAirframe> {
    if let Some(a) = airframe::preset(spec) {
        return Ok(NamedAirframe {
            name: spec.to_string(),
            airframe: *a,
        });
    }
    let names: Vec<&str> = airframe::PRESETS.iter().map(|(n, _)| *n).collect();
    if spec.trim().is_empty() {
        return Err(Error::Option {
            option: "airframe",
            reason: format!(
                "is empty: name a preset ({}) or an airframe file",
                names.join(", ")
            ),
        });
    }
    let path = Path::new(spec);
    if !path.exists() {
        return Err(Error::Option {
            option: "airframe",
            reason: format!(
                "'{spec}': no such preset or file (presets: {})",
                names.join(", ")
            ),
        });
    }
    let text = crate::error::read_text(path, 64 * 1024, "an airframe file").map_err(|e| {
        Error::Option {
            option: "airframe",
            reason: e.to_string(),
        }
    })?;
    parse(&text, spec)
}

/// Parses and validates an airframe file's text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<NamedAirframe> {
    let airframe: Airframe = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(0, |s| {
            text[..s.start.min(text.len())].matches('\n').count() + 1
        });
        Error::Airframe {
            origin: format!("{origin}:{line}"),
            reason: e.message().trim_end().replace('\n', " "),
        }
    })?;
    airframe.validate().map_err(|e| Error::Airframe {
        origin: format!(
            "{origin}:{}",
            crate::spec::line_of_path(text, e.field.name())
        ),
        reason: e.to_string(),
    })?;
    Ok(NamedAirframe {
        name: origin.to_string(),
        airframe,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_resolve_and_unknown_names_list_the_presets() {
        assert_eq!(resolve("f450-3s").unwrap().airframe, airframe::F450_3S);
        let e = resolve("no-such-frame").unwrap_err().to_string();
        assert!(
            e.contains("paper-lab") && e.contains("no-such-frame"),
            "{e}"
        );
    }

    #[test]
    fn preset_files_equal_the_built_in_presets() {
        for (name, preset) in airframe::PRESETS {
            let path = format!("{}/../airframes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            assert_eq!(resolve(&path).unwrap().airframe, *preset, "{path}");
        }
        let path = format!(
            "{}/../airframes/f450-3s-brushless.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        assert_eq!(
            resolve(&path).unwrap().airframe,
            airframe::F450_3S_BRUSHLESS,
            "{path}"
        );
    }

    #[test]
    fn files_are_validated_with_the_field_named() {
        let good = toml::to_string(&airframe::PAPER_LAB).unwrap();
        assert_eq!(
            parse(&good, "x.toml").unwrap().airframe,
            airframe::PAPER_LAB
        );
        let bad = good.replace("mass_kg = 1.2", "mass_kg = -3.0");
        let e = parse(&bad, "x.toml").unwrap_err().to_string();
        assert!(
            e.contains("x.toml") && e.contains("mass_kg") && e.contains("-3"),
            "{e}"
        );
        let e = parse("mass_kg = \"heavy\"", "y.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("y.toml:1:"), "{e}");
        // A misspelt key is refused with its line, not ignored.
        let e = parse("\n\nmass_gk = 0.9", "z.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("z.toml:3:") && e.contains("mass_gk"), "{e}");
    }
}
