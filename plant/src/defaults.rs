//! The defaults a model file may leave out, in one place that depends on
//! nothing: the model's types (`model`) and the editing of a file by
//! dotted path (`overrides`) both read them, so that `--set`,
//! `Model::param` and `fit.free` address an omitted parameter as if it
//! were written.

/// Default flow exponent of `internal_leakage`: the laminar leak.
pub const DEFAULT_LEAKAGE_EXPONENT: f64 = 1.0;

/// Default Stribeck shape δ of `load_friction`: the Gaussian drop.
pub const DEFAULT_STRIBECK_EXPONENT: f64 = 2.0;

/// The value an optional parameter of a plain table (`load.offset_n_m`)
/// takes when the file leaves it out (so that `--set`, [`Model::param`] and
/// `fit.free` can address it all the same).
pub(crate) fn optional_table_default(table: &str, key: &str) -> Option<toml::Value> {
    match (table, key) {
        ("load", "offset_n_m") => Some(toml::Value::Float(0.0)),
        ("controller", "dither_phase_rad") => Some(toml::Value::Float(0.0)),
        _ => None,
    }
}

/// The value an optional effect parameter takes when the file leaves it out
/// (so that `--set` and [`Model::param`] can address it all the same).
pub(crate) fn optional_default(effect: &str, key: &str) -> Option<toml::Value> {
    match (effect, key) {
        ("valve_stiction", "form") => Some(toml::Value::String("karnopp".into())),
        ("load_friction", "stribeck_exponent") => {
            Some(toml::Value::Float(DEFAULT_STRIBECK_EXPONENT))
        }
        ("internal_leakage", "flow_exponent") => Some(toml::Value::Float(DEFAULT_LEAKAGE_EXPONENT)),
        _ => None,
    }
}
