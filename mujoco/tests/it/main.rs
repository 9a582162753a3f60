//! fmscope-mujoco's tests, one binary: the MJCF that MuJoCo reads back, the
//! plant's load mechanics against MuJoCo's, MuJoCo inside the loop, and the
//! three-axis gimbal's inverse dynamics.

mod generator;
mod gimbal;
mod loop_mode;
mod mjcf;
mod verify;
