//! The plant's error type: every message names the key, argument, time or
//! state at fault and what was expected.

/// Everything that can go wrong building or running the simulated axis.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The model file is not valid TOML or does not match the schema.
    #[error("model file: {0}")]
    Parse(String),
    /// A parameter is outside its physical range.
    #[error("model parameter `{key}` = {value}: expected {expected}")]
    Range {
        key: String,
        value: f64,
        expected: String,
    },
    /// An effect or structure name that the catalogue does not have.
    #[error("unknown {what} `{name}`: expected one of {valid}")]
    UnknownName {
        what: &'static str,
        name: String,
        valid: String,
    },
    /// The same effect switched on twice.
    #[error("effect `{0}` is listed twice in the model file")]
    DuplicateEffect(String),
    /// A `--set path=value` override that does not name a parameter.
    #[error("--set {path}: {reason}")]
    Override { path: String, reason: String },
    /// An unparsable `--test` argument.
    #[error("--test \"{arg}\": {reason}; expected one of: {grammar}")]
    Test {
        arg: String,
        reason: String,
        grammar: &'static str,
    },
    /// Measured inputs handed to a subsystem are unusable.
    #[error("{what}: {reason}")]
    Input { what: &'static str, reason: String },
    /// The simulation left the physical envelope or produced a non-finite value.
    #[error("simulation diverged at t = {t_s:.6} s: state `{state}` = {value:e} ({why})")]
    Diverged {
        t_s: f64,
        state: &'static str,
        value: f64,
        why: &'static str,
    },
}
