//! Entity paths of a recording, in one place (the read-back tests and the
//! blueprint use the same functions).
//!
//! ```text
//! runs/<run>/signals/<signal>                       measured signals of the log
//! runs/<run>/<subsystem>/<output>/measured          a derived measurement (the load's rate)
//! runs/<run>/<subsystem>/<output>/model/<label>     each model's simulation from the measured inputs
//! runs/<run>/<subsystem>/<output>/residual/<label>  measured − simulated
//! runs/<run>/<subsystem>/<output>/band/<label>      ± the residual band (out of band = failing)
//! runs/<run>/<subsystem>/failing/<label>/<output>/<regime>
//!                                                   the failure lane: out-of-band intervals by regime
//! runs/<run>/<subsystem>/events                     a log line at each out-of-band interval
//! runs/<run>/<subsystem>/summary                    fit per model, or what is missing
//! runs/<run>/measures                               the seed's measures (markdown)
//! runs/<run>/steps                                  a log line per step, pass/fail
//! runs/<run>/frf/{gain,phase}/...                   the closed-loop response against frequency
//! documents/{models,fit,diagnosis}                  tables (markdown)
//! ```

/// A name as one entity-path part: ASCII letters, digits, `_`, `-` and `.`
/// kept, anything else `_`; a path's directories and extension dropped.
pub fn entity_key(name: &str) -> String {
    let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
    let stem = match base.rsplit_once('.') {
        Some((s, ext))
            if !s.is_empty()
                && ["csv", "parquet", "mcap", "toml"]
                    .contains(&ext.to_ascii_lowercase().as_str()) =>
        {
            s
        }
        _ => base,
    };
    let k: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if k.is_empty() { "_".into() } else { k }
}

pub(crate) fn run_root(run: &str) -> String {
    format!("runs/{run}")
}

pub(crate) fn signal(run: &str, sig: &str) -> String {
    format!("runs/{run}/signals/{sig}")
}

pub(crate) fn output(run: &str, sub: &str, out: &str) -> String {
    format!("runs/{run}/{sub}/{out}")
}

pub(crate) fn subsystem(run: &str, sub: &str) -> String {
    format!("runs/{run}/{sub}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inv_keys_are_path_safe_and_drop_directories_and_log_extensions() {
        assert_eq!(entity_key("/tmp/a b/step 10.mcap"), "step_10");
        assert_eq!(entity_key("held-sine_1_3.csv"), "held-sine_1_3");
        assert_eq!(entity_key("model.v2.toml"), "model.v2");
        assert_eq!(entity_key("sine 1 0.25"), "sine_1_0.25");
        assert_eq!(entity_key("ä"), "_");
        assert_eq!(entity_key(""), "_");
    }
}
