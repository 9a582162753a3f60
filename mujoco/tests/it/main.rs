//! fmscope-mujoco's tests, one binary: the MJCF that MuJoCo reads back, the
//! plant's load mechanics against MuJoCo's, and MuJoCo inside the loop.

mod generator;
mod loop_mode;
mod mjcf;
mod verify;
