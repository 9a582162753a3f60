//! Integration tests of fmscope-analysis, one binary, a module per topic.
//! Names say the truth checked: `val_python_control_*`, `val_scipy_*`,
//! `val_numpy_*` (independent implementations on the same data),
//! `val_analytic_*` (closed forms), `inv_*` (invariants and bad-input
//! behaviour).

mod support;

mod frf;
mod lpm;
mod rate;
mod report;
mod segment;
mod sine;
mod step;
mod stiction;
mod validate;
mod welch;
