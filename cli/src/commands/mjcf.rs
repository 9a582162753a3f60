//! `fmscope mjcf`: the load of a model file as MJCF, MuJoCo's model format
//! (pure text; MuJoCo itself is not linked for this), or with `--gimbal`
//! the three nested frames of a gimbal file (which needs MuJoCo: each
//! axis's inertia is read off MuJoCo's mass matrix at the zero pose).

use fmscope_mujoco::mjcf::{AxisMechanics, MjcfOptions};

use super::ModelArgs;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Travel stops ± [deg] of the actuator hinge (default: 10° beyond the
    /// command limiter's displacement limit; 0: none).
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub stops_deg: Option<f64>,
    /// MuJoCo's time step [s] (default: the plant's physics step).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub timestep: Option<f64>,
    /// Write the three-axis gimbal of this file instead (the frames of
    /// `simulate --gimbal`, a torque motor on each hinge limited to its
    /// axis's stall torque); each axis's model comes from the file.
    #[arg(long, value_name = "G.toml", conflicts_with_all = ["model", "structure", "effects", "sets", "seed", "stops_deg", "timestep"])]
    pub gimbal: Option<std::path::PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if let Some(g) = &a.gimbal {
        return gimbal(g);
    }
    let model = a.model.load()?;
    let axis = AxisMechanics::from_model(
        &model,
        &MjcfOptions {
            stops_deg: a.stops_deg,
            timestep_s: a.timestep,
        },
    )?;
    for note in axis.applied_by_stepper() {
        eprintln!(
            "note: not expressible in MJCF, applied by fmscope's MuJoCo stepper (simulate --mujoco): {note}"
        );
    }
    print!("{}", axis.mjcf());
    Ok(())
}

/// `--gimbal`: the gimbal file's frames and motors.
#[cfg(feature = "mujoco")]
fn gimbal(file: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    use fmscope_mujoco::gimbal_loop::GimbalFile;
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("reading gimbal file {}", file.display()))?;
    let spec =
        GimbalFile::from_toml(&text).with_context(|| format!("gimbal file {}", file.display()))?;
    let dir = file.parent().unwrap_or(std::path::Path::new("."));
    let models = spec.axis_models(dir, |p| {
        std::fs::read_to_string(p).map_err(|e| e.to_string())
    })?;
    print!("{}", spec.mjcf(&models));
    Ok(())
}

#[cfg(not(feature = "mujoco"))]
fn gimbal(_: &std::path::Path) -> anyhow::Result<()> {
    anyhow::bail!(
        "--gimbal: this fmscope was built without MuJoCo, which gives each axis's inertia; run scripts/setup, then build it with `cargo build --release -p fmscope-cli --features mujoco`"
    )
}
