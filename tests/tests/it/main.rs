//! All cross-crate tests in one binary, a module per topic (ripgrep style).
//! Names say which truth they check: `val_seed_fig*` the seed's figures,
//! `inv_*` physical invariants, `regress_*` our own earlier output.

mod bad_input;
mod diagnose;
mod effects;
mod fit;
mod indep;
mod invariants;
mod layering;
mod model_check;
mod real_data;
mod seed_figures;
mod trend;
