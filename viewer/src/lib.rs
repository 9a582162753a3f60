//! fmscope-viewer: fmscope's results as [rerun](https://rerun.io)
//! recordings. The principal type is [`Scene`]: the runs of a test, each
//! model's simulation of every subsystem from the run's measured inputs, the
//! residuals, where each model fails, the seed's measures and the fit and
//! diagnosis tables, computed once ([`Scene::compute`]) and then written to
//! a recording ([`Scene::record`]) laid out by a blueprint sent from Rust
//! ([`Scene::blueprint`]): a tab per subsystem with the demand, the
//! measurement and every model overlaid, the residuals under them and the
//! failure lane.
//!
//! This is the only crate of the workspace that depends on rerun; plant,
//! ingest and analysis stay free of it (`tests/tests/it/layering.rs`).
//!
//! ```
//! use std::collections::BTreeMap;
//! use fmscope_analysis::checking::fit::RunData;
//! use fmscope_viewer::{ModelInput, Scene, SceneOptions, Sink};
//!
//! // Half a second of a log: a 2 Hz sine the axis follows exactly.
//! let t: Vec<f64> = (0..2000).map(|i| i as f64 / 4000.0).collect();
//! let demand: Vec<f64> = t.iter().map(|t| (12.6 * t).sin()).collect();
//! let runs = [RunData {
//!     name: "run.csv".into(),
//!     test: String::new(),
//!     t,
//!     signals: BTreeMap::from([("demand_pos".into(), demand.clone()), ("pos".into(), demand)]),
//! }];
//! let models = [ModelInput::new("default", fmscope_plant::Model::default_axis())];
//! let scene = Scene::compute(&runs, &models, &SceneOptions::default());
//! // The valve needs `drive`, which this log lacks: the recording says so.
//! assert!(scene.warnings.iter().any(|w| w.contains("valve") && w.contains("drive")));
//! let path = std::env::temp_dir().join(format!("fmscope-doc-{}.rrd", std::process::id()));
//! let sink = Sink::Save(path.clone());
//! let rec = fmscope_viewer::open_scene(&sink, &scene)?;
//! scene.record(&rec)?;
//! fmscope_viewer::finish(&rec, &sink)?;
//! assert!(std::fs::metadata(&path).unwrap().len() > 0);
//! # std::fs::remove_file(&path).ok();
//! # Ok::<(), fmscope_viewer::ViewerError>(())
//! ```

mod bode;
pub mod columns;
pub mod docs;
mod error;
mod identity;
mod layout;
mod measures;
mod paths;
mod record;
mod scene;
mod sink;
pub mod stream;
pub mod trend;

pub use error::{Result, ViewerError};
pub use identity::App;
pub use paths::entity_key;
pub use rerun::RecordingStream;
pub use scene::{
    Documents, Measured, ModelInput, ModelSummary, ModelTrace, OutputScene, RunScene, Scene,
    SceneOptions, SubsystemScene, Tab,
};
pub use sink::{DEFAULT_URL, Sink, finish, normalise_url, open, open_scene, probe};

/// The one timeline of every recording: the run's own time since its start
/// \[s\] (a duration timeline).
pub const TIMELINE: &str = "t";
