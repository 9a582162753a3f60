//! `fmscope mjcf`: the load of a model file as MJCF, MuJoCo's model format
//! (pure text; MuJoCo itself is not linked for this).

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
}

pub fn run(a: Args) -> anyhow::Result<()> {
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
