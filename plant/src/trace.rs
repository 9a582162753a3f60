//! The output of a run: every signal of `log-format.md` at the controller
//! rate, plus plant internals under extra names, with the run metadata.

/// A named signal with its unit (the log's units).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signal {
    pub name: &'static str,
    pub unit: &'static str,
}

const fn sig(name: &'static str, unit: &'static str) -> Signal {
    Signal { name, unit }
}

/// Every signal a simulated run carries, in column order. `dp_demand` is
/// left out for the `displacement` structure, which has no pressure loop.
pub const SIGNALS: [Signal; 19] = [
    sig("t", "s"),
    sig("demand_pos", "deg"),
    sig("demand_vel", "deg/s"),
    sig("demand_acc", "deg/s^2"),
    sig("command_pos", "deg"),
    sig("command_vel", "deg/s"),
    sig("command_acc", "deg/s^2"),
    sig("pos", "deg"),
    sig("vel", "deg/s"),
    sig("dp", "bar"),
    sig("dp_demand", "bar"),
    sig("drive", "V"),
    sig("current", "mA"),
    sig("supply_pressure", "bar"),
    // Plant internals (not in the log contract; readers keep them).
    sig("spool_pos", "1"),
    sig("flow_lpm", "L/min"),
    sig("true_pos", "deg"),
    sig("true_vel", "deg/s"),
    sig("true_dp", "bar"),
];

/// A run taken apart: signals, their columns, and the metadata.
pub type TraceParts = (Vec<Signal>, Vec<Vec<f64>>, Vec<(String, String)>);

/// The columns of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    signals: Vec<Signal>,
    columns: Vec<Vec<f64>>,
    meta: Vec<(String, String)>,
}

impl Trace {
    pub(crate) fn new(
        signals: Vec<Signal>,
        columns: Vec<Vec<f64>>,
        meta: Vec<(String, String)>,
    ) -> Self {
        Self {
            signals,
            columns,
            meta,
        }
    }

    /// The signals, in column order.
    pub fn signals(&self) -> &[Signal] {
        &self.signals
    }

    /// The column of a signal, by name.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.signals
            .iter()
            .position(|s| s.name == name)
            .map(|i| self.columns[i].as_slice())
    }

    /// All columns, in the order of [`Trace::signals`].
    pub fn columns(&self) -> &[Vec<f64>] {
        &self.columns
    }

    /// Run metadata, in a fixed order.
    pub fn metadata(&self) -> &[(String, String)] {
        &self.meta
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// Whether the run has no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Consume into (signals, columns, metadata).
    pub fn into_parts(self) -> TraceParts {
        (self.signals, self.columns, self.meta)
    }

    /// Consume into the columns by the log's names, in the trace's order
    /// (`t` first), and the metadata by key: what a log table is made of.
    pub fn into_named_columns(
        self,
    ) -> (
        Vec<(String, Vec<f64>)>,
        std::collections::BTreeMap<String, String>,
    ) {
        let columns = self
            .signals
            .iter()
            .zip(self.columns)
            .map(|(s, c)| (s.name.to_string(), c))
            .collect();
        (columns, self.meta.into_iter().collect())
    }
}
