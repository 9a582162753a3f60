//! MuJoCo beside fmscope's simulated axis. [`mjcf::AxisMechanics`] is the
//! load of a model file as MuJoCo is given it, and writes its MJCF (pure
//! text: `fmscope mjcf`); with the `engine` feature (default),
//! [`engine::MujocoLoad`] compiles it with MuJoCo 3.17.0 and steps it, alone
//! under a torque history (the verification of the plant's mechanics) or
//! inside the closed loop as the plant's
//! [`LoadMechanics`](fmscope_plant::LoadMechanics) (an independent generator
//! of logs for the hidden-effect suite).
//!
//! ```
//! let model = fmscope_plant::Model::default_with("pressure_rate", &["load_friction"]).unwrap();
//! let axis = fmscope_mujoco::mjcf::AxisMechanics::from_model(&model, &Default::default()).unwrap();
//! assert_eq!(axis.frictionloss_n_m(), 30.0); // the breakaway level Ts
//! # #[cfg(feature = "engine")] {
//! use fmscope_plant::{LoadMechanics, Procedure, RunOptions, Simulation};
//! let load = fmscope_mujoco::engine::MujocoLoad::new(axis).unwrap();
//! let run = Simulation::new(&model, &Procedure::parse("step 1").unwrap(),
//!     RunOptions { duration_s: Some(0.2), ..Default::default() }).unwrap()
//!     .with_load_mechanics(Box::new(load)).unwrap()
//!     .run().unwrap();
//! let pos = run.column("true_pos").unwrap();
//! assert!((pos[pos.len() - 1] - 1.0).abs() < 0.05);
//! # }
//! ```

#[cfg(feature = "engine")]
pub mod engine;
#[cfg(feature = "engine")]
pub mod gimbal;
#[cfg(feature = "engine")]
pub mod gimbal_loop;
#[cfg(feature = "engine")]
pub mod hwil;
pub mod mjcf;
