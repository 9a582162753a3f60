//! The simulated hydraulic FMS axis: [`Simulation`] runs one axis of a flight
//! motion simulator in closed loop — command limiter, one of the four
//! controller structures of Vu & Thamm (SPIE 8015, 2011, §4.3), servo
//! amplifier, servo valve, actuator, load and sensors — with the physical
//! effects of the catalogue ([`Effect`]) switched on by name in a typed
//! [`Model`] file. No I/O, no allocation per sample beyond the output
//! columns, deterministic for a given model and seed.
//!
//! ```
//! use fmscope_plant::{Model, Procedure, RunOptions, Simulation};
//!
//! let mut model = Model::default_axis();
//! model.add_effect("valve_stiction").unwrap();
//! let test = Procedure::parse("sine 1 30").unwrap();
//! let run = Simulation::new(&model, &test, RunOptions { duration_s: Some(1.0), ..Default::default() })
//!     .unwrap()
//!     .run()
//!     .unwrap();
//! assert_eq!(run.len(), 4001); // 1 s at the default 4 kHz controller rate
//! assert!(run.column("dp").is_some());
//! ```

mod actuator;
mod controller;
mod defaults;
mod error;
mod friction;
mod limiter;
mod load;
mod mechanics;
pub mod model;
mod overrides;
pub mod procedure;
mod sim;
mod stiction;
pub mod subsystem;
mod trace;
mod valve;

pub use actuator::Actuator;
pub use controller::{Biquad, Controller};
pub use error::PlantError;
pub use friction::{StickSlip, Stribeck};
pub use limiter::CommandLimiter;
pub use load::{Load, Resonance};
pub use mechanics::{LoadMechanics, LoadState};
pub use model::{
    DEFAULT_LEAKAGE_EXPONENT, EFFECT_NAMES, Effect, FitSpec, FreeParam, LEAKAGE_TRANSITION_FRAC,
    MODEL_FILE_HEADER, Model, STRUCTURE_NAMES, StictionForm, Structure, leakage_null_slope_factor,
};
pub use procedure::{
    DIAGNOSIS_FIT_SET, DIAGNOSIS_HELD_SET, Demand, Procedure, STANDARD_TEST_SET, SampledDemand,
};
pub use sim::{RunOptions, Simulation, load_of};
pub use stiction::{
    AnchorLaw, AnchoredStiction, CommandStiction, CommandStictionState, TwoParameterStiction,
};
pub use trace::{SIGNALS, Signal, Trace};
pub use valve::ServoValve;
