//! With MuJoCo linked (the `mujoco` feature, or a workspace build that
//! unifies `fmscope-mujoco/engine` in), the binary finds `libmujoco.so`
//! through an rpath to MUJOCO_DYNAMIC_LINK_DIR (`.cargo/config.toml`:
//! the `.mujoco/lib` that `scripts/setup` makes).
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.to_string_lossy());
    }
}
