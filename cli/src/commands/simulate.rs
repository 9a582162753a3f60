//! `fmscope simulate`: run a test procedure on the simulated axis.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use fmscope_plant::{Procedure, RunOptions, SampledDemand, Simulation, Trace};

use super::ModelArgs;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub model: ModelArgs,
    /// The test procedure: `step AMP_DEG`, `sine FREQ_HZ AMP_DEG`,
    /// `chirp F0_HZ F1_HZ AMP_DEG DURATION_S`, `multisine F0_HZ F1_HZ AMP_DEG DURATION_S`,
    /// `peak-rate`, `inner-stiction FREQ_HZ AMP_V`, `replay FILE`.
    #[arg(long, value_name = "TEST")]
    pub test: String,
    /// Length of the run [s]; default: the test's own.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// The log to write: .csv, .parquet or .mcap.
    #[arg(long, value_name = "FILE", required_unless_present = "stream")]
    pub out: Option<PathBuf>,
    /// Send the run as the table's UDP telemetry to a logger at ADDR
    /// (`fmscope log --listen ADDR`), sample by sample as it is simulated.
    #[arg(long, value_name = "ADDR")]
    pub stream: Option<std::net::SocketAddr>,
    /// With --stream: pace the packets in real time (default: as fast as
    /// 100 000 samples/s, 25 times a 4 kHz table).
    #[arg(long, requires = "stream")]
    pub realtime: bool,
    /// Step the load (inertia, friction, resonance, stops) with MuJoCo
    /// inside the closed loop instead of the plant's own integrator: logs
    /// whose mechanics fmscope did not write. Needs a build with
    /// `--features mujoco` (see the README).
    #[arg(long)]
    pub mujoco: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let model = a.model.load()?;
    let test = Procedure::parse(&a.test)?;
    let replay = match &test {
        Procedure::Replay { path } => Some(read_demand(Path::new(path))?),
        _ => None,
    };
    let sim = Simulation::new(
        &model,
        &test,
        RunOptions {
            duration_s: a.duration,
            replay,
            ..Default::default()
        },
    )?;
    let sim = if a.mujoco {
        mujoco_load(sim, &model)?
    } else {
        sim
    };
    let n = sim.len();
    if let Some(addr) = a.stream {
        return stream(sim, addr, a.realtime, &model.run.axis, a.out.as_deref());
    }
    let out = a
        .out
        .as_ref()
        .expect("clap requires --out without --stream");
    let trace = sim.run()?;
    let log = to_runlog(trace)?;
    ingest::write(out, &[log]).with_context(|| format!("writing {}", out.display()))?;
    eprintln!(
        "wrote {} samples ({:.3} s at {} Hz) to {}",
        n,
        (n - 1) as f64 / model.controller.rate_hz,
        model.controller.rate_hz,
        out.display()
    );
    Ok(())
}

/// The run with its load stepped by MuJoCo.
#[cfg(feature = "mujoco")]
fn mujoco_load(sim: Simulation, model: &fmscope_plant::Model) -> anyhow::Result<Simulation> {
    let load = fmscope_mujoco::engine::MujocoLoad::from_model(model, &Default::default())?;
    let axis = load.axis();
    for note in axis.applied_by_stepper() {
        eprintln!("note: applied by the MuJoCo stepper as a generalised force: {note}");
    }
    Ok(sim.with_load_mechanics(Box::new(load))?)
}

#[cfg(not(feature = "mujoco"))]
fn mujoco_load(_: Simulation, _: &fmscope_plant::Model) -> anyhow::Result<Simulation> {
    anyhow::bail!(
        "--mujoco: this fmscope was built without MuJoCo; run scripts/setup, then build it with `cargo build --release -p fmscope-cli --features mujoco`"
    )
}

/// The simulated axis standing in for the table: each controller sample is
/// sent as it is computed; `out`, if given, also gets the whole run.
fn stream(
    mut sim: Simulation,
    addr: std::net::SocketAddr,
    realtime: bool,
    axis: &str,
    out: Option<&Path>,
) -> anyhow::Result<()> {
    use ingest::live::{Pace, Sender, SenderOptions};
    let names: Vec<String> = sim.signals().iter().map(|s| s.name.to_string()).collect();
    let opts = SenderOptions {
        pace: if realtime {
            Pace::Realtime
        } else {
            Pace::SamplesPerSec(100_000.0)
        },
        ..SenderOptions::default()
    };
    let mut sender = Sender::connect(addr, axis, &names, opts)?;
    let meta = sim.metadata().to_vec();
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    while let Some(row) = sim.step()? {
        sender.send_row(&row)?;
        if out.is_some() {
            for (c, v) in columns.iter_mut().zip(&row) {
                c.push(*v);
            }
        }
    }
    let sent = sender.finish()?;
    eprintln!("sent {sent} samples to {addr}");
    if let Some(out) = out {
        let meta: BTreeMap<String, String> = meta.into_iter().collect();
        let log =
            ingest::RunLog::from_columns(axis, meta, names.into_iter().zip(columns).collect())?;
        ingest::write(out, &[log]).with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote the same {sent} samples to {}", out.display());
    }
    Ok(())
}

/// A simulated run as a log table (the log's names and units already).
pub fn to_runlog(trace: Trace) -> anyhow::Result<ingest::RunLog> {
    let (signals, columns, meta) = trace.into_parts();
    let meta: BTreeMap<String, String> = meta.into_iter().collect();
    let axis = meta.get("axis").cloned().unwrap_or_else(|| "inner".into());
    let columns = signals
        .iter()
        .zip(columns)
        .map(|(s, c)| (s.name.to_string(), c))
        .collect();
    Ok(ingest::RunLog::from_columns(axis, meta, columns)?)
}

/// The demand columns of a log, for `replay FILE`.
fn read_demand(path: &Path) -> anyhow::Result<SampledDemand> {
    let log = ingest::read(path, None).with_context(|| format!("replay {}", path.display()))?;
    let get = |name: &str| log.column(name).map(<[f64]>::to_vec);
    Ok(SampledDemand {
        t_s: log.t_s().to_vec(),
        pos_deg: get("demand_pos")
            .with_context(|| format!("replay {}: no `demand_pos` column", path.display()))?,
        vel_deg_s: get("demand_vel"),
        acc_deg_s2: get("demand_acc"),
    })
}
