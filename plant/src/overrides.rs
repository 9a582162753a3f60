//! `--set path=value`: edit one scalar of a model file by its dotted path
//! before the file is typed and validated, so an override obeys exactly the
//! same schema and ranges as the file itself. An optional effect parameter
//! that the file leaves out (`effects.valve_stiction.form`,
//! `effects.load_friction.stribeck_exponent`), or an optional parameter of a
//! plain table (`load.offset_n_m`), is addressed at its default.

use std::borrow::Cow;

use crate::PlantError;
use crate::model::{optional_default, optional_table_default};

/// The node at a dotted path (`effects.NAME.param` addresses the effect; an
/// optional effect parameter left out of the file reads as its default).
fn node_at<'a>(root: &'a toml::Value, path: &str) -> Result<Cow<'a, toml::Value>, PlantError> {
    let err = |reason: String| PlantError::Override {
        path: path.into(),
        reason,
    };
    let parts: Vec<&str> = path.split('.').collect();
    let mut node = root;
    let mut effect: Option<&str> = None;
    let mut table: Option<&str> = None;
    let mut i = 0;
    while i < parts.len() {
        let key = parts[i];
        let Some(child) = node.get(key) else {
            let default = match effect {
                Some(e) => optional_default(e, key),
                None => table.and_then(|t| optional_table_default(t, key)),
            };
            return match default {
                Some(v) if i + 1 == parts.len() => Ok(Cow::Owned(v)),
                _ => Err(err(format!("no `{key}` in the model"))),
            };
        };
        effect = None;
        table = (i == 0).then_some(key);
        node = if key == "effects" && i + 1 < parts.len() {
            let name = parts[i + 1];
            effect = Some(name);
            i += 1;
            child
                .as_array()
                .and_then(|items| {
                    items
                        .iter()
                        .find(|e| e.get("kind").and_then(toml::Value::as_str) == Some(name))
                })
                .ok_or_else(|| err(format!("effect `{name}` is not on in this model")))?
        } else {
            child
        };
        i += 1;
    }
    Ok(Cow::Borrowed(node))
}

/// The number at a dotted path.
pub fn get_path(root: &toml::Value, path: &str) -> Result<f64, PlantError> {
    match node_at(root, path)?.as_ref() {
        toml::Value::Float(v) => Ok(*v),
        toml::Value::Integer(v) => Ok(*v as f64),
        _ => Err(PlantError::Override {
            path: path.into(),
            reason: "not a number".into(),
        }),
    }
}

/// Set the number at a dotted path (which must already hold a number).
pub fn set_number(root: &mut toml::Value, path: &str, value: f64) -> Result<(), PlantError> {
    get_path(root, path)?;
    set_path(root, path, &format!("{value:e}"))
}

/// Set the scalar at `path` (dotted; `effects.NAME.param` addresses the effect
/// of that kind) to `raw`, parsed as the type the file already has there.
pub fn set_path(root: &mut toml::Value, path: &str, raw: &str) -> Result<(), PlantError> {
    let err = |reason: String| PlantError::Override {
        path: path.into(),
        reason,
    };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(err("empty path segment".into()));
    }
    let mut node = root;
    let mut effect: Option<&str> = None;
    let mut i = 0;
    while i + 1 < parts.len() {
        let key = parts[i];
        let toml::Value::Table(t) = node else {
            return Err(err(format!("`{key}` is not inside a table")));
        };
        let child = t
            .get_mut(key)
            .ok_or_else(|| err(format!("no table `{key}` in the model")))?;
        effect = None;
        node = if key == "effects" {
            let toml::Value::Array(items) = child else {
                return Err(err("`effects` is not a list".into()));
            };
            {
                let name = parts[i + 1];
                effect = Some(name);
                i += 1;
                items
                    .iter_mut()
                    .find(|e| e.get("kind").and_then(toml::Value::as_str) == Some(name))
                    .ok_or_else(|| {
                        err(format!(
                            "effect `{name}` is not on in this model (add it with --effect {name})"
                        ))
                    })?
            }
        } else {
            child
        };
        i += 1;
    }
    let leaf = parts[parts.len() - 1];
    let table = node
        .as_table_mut()
        .ok_or_else(|| err("the parent of the last segment is not a table".into()))?;
    let default = match effect {
        Some(e) => optional_default(e, leaf),
        None if parts.len() == 2 => optional_table_default(parts[0], leaf),
        None => None,
    };
    let old = table
        .get(leaf)
        .or(default.as_ref())
        .ok_or_else(|| err(format!("no parameter `{leaf}` here")))?;
    let new = match old {
        toml::Value::Float(_) | toml::Value::Integer(_) if leaf != "seed" => raw
            .trim()
            .parse::<f64>()
            .map(toml::Value::Float)
            .map_err(|_| err(format!("`{raw}` is not a number")))?,
        toml::Value::Integer(_) => raw
            .trim()
            .parse::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| err(format!("`{raw}` is not a whole number")))?,
        toml::Value::Boolean(_) => raw
            .trim()
            .parse::<bool>()
            .map(toml::Value::Boolean)
            .map_err(|_| err(format!("`{raw}` is not true or false")))?,
        toml::Value::String(_) => toml::Value::String(raw.into()),
        _ => return Err(err("only scalars can be set".into())),
    };
    table.insert(leaf.into(), new);
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::model::{DEFAULT_STRIBECK_EXPONENT, Effect, Model, StictionForm};

    fn file_with(effects: &[&str]) -> String {
        Model::default_with("pressure_rate", effects)
            .unwrap()
            .to_toml()
    }

    /// The new optional fields are left out of a default file, so existing
    /// files print exactly as before, and `--set` still reaches them.
    #[test]
    fn set_reaches_the_optional_form_and_stribeck_exponent() {
        let text = file_with(&["valve_stiction", "load_friction"]);
        assert!(!text.contains("form") && !text.contains("stribeck_exponent"));
        let sets = [
            ("effects.valve_stiction.form".into(), "two_parameter".into()),
            ("effects.load_friction.stribeck_exponent".into(), "1".into()),
        ];
        let m = Model::from_toml_with(&text, &sets, &[]).unwrap();
        assert!(matches!(
            m.effect("valve_stiction"),
            Some(Effect::ValveStiction {
                form: StictionForm::TwoParameter,
                static_frac: 0.014,
                coulomb_frac: 0.007,
            })
        ));
        assert!(matches!(
            m.effect("load_friction"),
            Some(Effect::LoadFriction { stribeck_exponent, .. }) if *stribeck_exponent == 1.0
        ));
        // It prints the non-default values and reads them back unchanged.
        let printed = m.to_toml();
        assert!(printed.contains("form = \"two_parameter\""), "{printed}");
        assert!(printed.contains("stribeck_exponent = 1.0"), "{printed}");
        assert_eq!(Model::from_toml(&printed).unwrap(), m);
        // `--effect` then `--set` on the effect just added.
        let m2 = Model::from_toml_with(
            &file_with(&[]),
            &sets,
            &["valve_stiction".into(), "load_friction".into()],
        )
        .unwrap();
        assert_eq!(m2.effects, m.effects);
    }

    #[test]
    fn param_reads_the_default_exponent_and_refuses_the_form() {
        let m = Model::default_with("pressure_rate", &["valve_stiction", "load_friction"]).unwrap();
        assert_eq!(
            m.param("effects.load_friction.stribeck_exponent").unwrap(),
            DEFAULT_STRIBECK_EXPONENT
        );
        let e = m.param("effects.valve_stiction.form").unwrap_err();
        assert!(e.to_string().contains("not a number"), "{e}");
        let m3 = m
            .with_param("effects.load_friction.stribeck_exponent", 3.0)
            .unwrap();
        assert_eq!(
            m3.param("effects.load_friction.stribeck_exponent").unwrap(),
            3.0
        );
        // An optional key of one effect is not one of another.
        assert!(m.param("effects.valve_stiction.stribeck_exponent").is_err());
    }

    /// `load.offset_n_m` is left out of a default file, reads as 0, and
    /// `--set` and `with_param` reach it; a non-finite value is refused.
    #[test]
    fn set_reaches_the_optional_load_offset() {
        let text = file_with(&[]);
        assert!(!text.contains("offset_n_m"), "{text}");
        let m = Model::from_toml(&text).unwrap();
        assert_eq!(m.param("load.offset_n_m").unwrap(), 0.0);
        let m2 = Model::from_toml_with(&text, &[("load.offset_n_m".into(), "-3.5".into())], &[])
            .unwrap();
        assert_eq!(m2.load.offset_n_m, -3.5);
        assert!(m2.to_toml().contains("offset_n_m = -3.5"));
        assert_eq!(
            m.with_param("load.offset_n_m", 2.0)
                .unwrap()
                .load
                .offset_n_m,
            2.0
        );
        let e = Model::from_toml_with(&text, &[("load.offset_n_m".into(), "inf".into())], &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("load.offset_n_m") && e.contains("finite"), "{e}");
        // An unknown key of the same table is still refused.
        assert!(m.param("load.offset").is_err());
    }

    /// The leakage's flow exponent: left out of a default file, read as 1
    /// (laminar), reached by `--set`, printed when not 1, and refused outside
    /// [0.5, 1] by name.
    #[test]
    fn set_reaches_the_leakage_flow_exponent_and_refuses_its_range() {
        let text = file_with(&["internal_leakage"]);
        assert!(!text.contains("flow_exponent"), "{text}");
        let m = Model::from_toml(&text).unwrap();
        assert_eq!(
            m.param("effects.internal_leakage.flow_exponent").unwrap(),
            1.0
        );
        assert_eq!(
            m.effect("internal_leakage").unwrap().form_name(),
            Some("laminar")
        );
        let set = |raw: &str| {
            Model::from_toml_with(
                &text,
                &[("effects.internal_leakage.flow_exponent".into(), raw.into())],
                &[],
            )
        };
        let half = set("0.5").unwrap();
        assert_eq!(
            half.effect("internal_leakage").unwrap().form_name(),
            Some("power_law")
        );
        let printed = half.to_toml();
        assert!(printed.contains("flow_exponent = 0.5"), "{printed}");
        assert_eq!(Model::from_toml(&printed).unwrap(), half);
        for bad in ["0.45", "1.2"] {
            let e = set(bad).unwrap_err().to_string();
            assert!(e.contains("flow_exponent") && e.contains("[0.5, 1]"), "{e}");
        }
    }

    /// Out of range: δ outside [0.5, 4], fd > fs in either form, an unknown form.
    #[test]
    fn bad_forms_and_exponents_are_refused_with_the_range() {
        let text = file_with(&["valve_stiction", "load_friction"]);
        let set = |path: &str, raw: &str| {
            Model::from_toml_with(&text, &[(path.into(), raw.into())], &[])
                .unwrap_err()
                .to_string()
        };
        let e = set("effects.load_friction.stribeck_exponent", "0.4");
        assert!(
            e.contains("stribeck_exponent") && e.contains("[0.5, 4]"),
            "{e}"
        );
        let e = set("effects.load_friction.stribeck_exponent", "4.5");
        assert!(e.contains("[0.5, 4]"), "{e}");
        let e = set("effects.valve_stiction.form", "lugre");
        assert!(
            ["karnopp", "two_parameter", "kano", "choudhury"]
                .iter()
                .all(|f| e.contains(f)),
            "the refusal lists every form: {e}"
        );
        // Each form named in the refusal is taken, and printed back.
        for form in ["kano", "choudhury"] {
            let m = Model::from_toml_with(
                &text,
                &[("effects.valve_stiction.form".into(), form.into())],
                &[],
            )
            .unwrap();
            assert_eq!(
                m.effect("valve_stiction").and_then(|e| e.form_name()),
                Some(form)
            );
            assert!(m.to_toml().contains(&format!("form = \"{form}\"")));
        }
        let e = Model::from_toml_with(
            &text,
            &[
                ("effects.valve_stiction.form".into(), "two_parameter".into()),
                ("effects.valve_stiction.coulomb_frac".into(), "0.02".into()),
            ],
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("coulomb_frac"), "{e}");
    }
}
