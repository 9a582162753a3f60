//! `--set path=value`: edit one scalar of a model file by its dotted path
//! before the file is typed and validated, so an override obeys exactly the
//! same schema and ranges as the file itself. An optional effect parameter
//! that the file leaves out (`effects.valve_stiction.form`,
//! `effects.load_friction.stribeck_exponent`), or an optional parameter of a
//! plain table (`load.offset_n_m`), is addressed at its default.

use std::borrow::Cow;

use crate::PlantError;
use crate::defaults::{optional_default, optional_table_default};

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
