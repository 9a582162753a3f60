//! fmscope-mujoco's tests, one binary: the MJCF that MuJoCo reads back, the
//! plant's load mechanics against MuJoCo's, MuJoCo inside the loop, and the
//! three-axis gimbal: its inverse dynamics and its closed loop.

mod generator;
mod gimbal;
mod gimbal_loop;
mod hwil;
mod loop_mode;
mod mjcf;
mod verify;
