//! With the `engine` feature, embed the directory of `libmujoco.so`
//! (MUJOCO_DYNAMIC_LINK_DIR, set by `.cargo/config.toml` to the
//! `.mujoco/lib` that `scripts/setup` makes) as an rpath of this crate's
//! tests, examples and benches, so they run without LD_LIBRARY_PATH.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_ENGINE").is_some()
        && let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR")
    {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.to_string_lossy());
    }
}
