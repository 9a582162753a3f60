//! `fmscope simulate`: run a test procedure on the simulated axis.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use fmscope_plant::{Procedure, RunOptions, SampledDemand, Simulation};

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
    /// Simulate the three-axis gimbal of this file instead of one axis:
    /// each axis with its own controller and valve, the frames stepped by
    /// MuJoCo. `--test` is `hwil FILE` (a missile's body rates, CSV
    /// t_s,p_deg_s,q_deg_s,r_deg_s), `fig24 [AMP_DEG]` (the seed's Fig. 24
    /// edge: each axis a sine at half its Eq. 2 bandwidth) or any one-axis
    /// test, given to all three. Writes one MCAP with the three axes.
    /// Needs `--features mujoco`.
    #[arg(long, value_name = "G.toml", conflicts_with_all = ["model", "structure", "mujoco", "stream"])]
    pub gimbal: Option<PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if let Some(g) = &a.gimbal {
        // Each axis's model comes from the gimbal file: a one-axis option
        // would have no axis to act on, so it is refused, never ignored.
        let given: Vec<&str> = [
            ("--seed", a.model.seed.is_some()),
            ("--set", !a.model.sets.is_empty()),
            ("--effect", !a.model.effects.is_empty()),
        ]
        .into_iter()
        .filter_map(|(flag, on)| on.then_some(flag))
        .collect();
        if !given.is_empty() {
            anyhow::bail!(
                "--gimbal {}: {} not applied to a gimbal (each axis's model, its effects and noise seed come from the gimbal file's axis models): set them in those model files",
                g.display(),
                given.join(", ") + if given.len() == 1 { " is" } else { " are" }
            );
        }
        let out = a
            .out
            .as_ref()
            .expect("clap requires --out without --stream");
        return gimbal(g, &a.test, a.duration, out);
    }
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
    let log = fmscope_glue::runlog_of(trace)?;
    fmscope_ingest::write(out, &[log]).with_context(|| format!("writing {}", out.display()))?;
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

/// `--gimbal`: the three axes in closed loop, one MCAP.
#[cfg(feature = "mujoco")]
fn gimbal(file: &Path, test: &str, duration_s: Option<f64>, out: &Path) -> anyhow::Result<()> {
    use fmscope_mujoco::gimbal_loop::{self, AxisDemand, GimbalFile};
    use fmscope_mujoco::hwil::{self, BodyRates};
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("reading gimbal file {}", file.display()))?;
    let spec =
        GimbalFile::from_toml(&text).with_context(|| format!("gimbal file {}", file.display()))?;
    let dir = file.parent().unwrap_or(Path::new("."));
    let models = spec.axis_models(dir, |p| {
        std::fs::read_to_string(p).map_err(|e| e.to_string())
    })?;
    let words: Vec<&str> = test.split_whitespace().collect();
    let demands: [AxisDemand; 3] = match words.as_slice() {
        ["hwil", path] => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading HWIL profile {path}"))?;
            BodyRates::from_csv(&text, path)?.gimbal_demands(1e-3, path)?
        }
        ["hwil", ..] => anyhow::bail!("--test \"{test}\": expected `hwil FILE`"),
        ["fig24", rest @ ..] => {
            let amp_deg = match rest {
                [] => 2.0,
                [a] => a
                    .parse::<f64>()
                    .ok()
                    .filter(|a| a.is_finite() && *a > 0.0)
                    .with_context(|| {
                        format!("--test \"{test}\": AMP_DEG `{a}` is not a number > 0")
                    })?,
                _ => anyhow::bail!("--test \"{test}\": expected `fig24 [AMP_DEG]`"),
            };
            let (d, f) = hwil::fig24(&models, amp_deg);
            eprintln!(
                "fig24: sines of {amp_deg}° at {:.2} / {:.2} / {:.2} Hz (outer / middle / inner), half the Eq. 2 bandwidth at the limiters' acceleration",
                f[0], f[1], f[2]
            );
            d
        }
        _ => {
            let p = Procedure::parse(test)?;
            if matches!(p, Procedure::Replay { .. }) {
                anyhow::bail!("--gimbal --test \"{test}\": use `hwil FILE` for a sampled profile");
            }
            std::array::from_fn(|_| AxisDemand::test(p.clone()))
        }
    };
    let g = spec.gimbal();
    let run = gimbal_loop::simulate(&g, &models, &demands, duration_s)?;
    let alone = gimbal_loop::simulate_uncoupled(&models, &demands, duration_s)?;
    let summary = gimbal_loop::summarise(&run, &alone, 0);
    eprintln!(
        "| axis | peak actuator torque (N·m) | peak coupling (N·m) | coupling / actuator | RMS error, coupled (deg) | RMS error, one-axis (deg) | RMS error the coupling adds (deg) |"
    );
    eprintln!("|---|---|---|---|---|---|---|");
    for (i, s) in summary.iter().enumerate() {
        eprintln!(
            "| {} | {:.1} | {:.2} | {:.2} % | {:.3e} | {:.3e} | {:.3e} |",
            ["outer", "middle", "inner"][i],
            s.peak_actuator_n_m,
            s.peak_coupling_n_m,
            s.coupling_pct(),
            s.rms_error_coupled_deg,
            s.rms_error_uncoupled_deg,
            s.rms_coupling_error_deg
        );
    }
    let n = run.traces[0].len();
    let gimbal_loop::GimbalRun {
        traces,
        actuator_torque_n_m,
        coupling_n_m,
    } = run;
    let mut logs = Vec::with_capacity(3);
    for (((trace, torque), coupling), twin) in traces
        .into_iter()
        .zip(actuator_torque_n_m)
        .zip(coupling_n_m)
        .zip(&alone)
    {
        let (mut cols, mut meta) = trace.into_named_columns();
        meta.insert("gimbal".into(), file.display().to_string());
        let axis = meta.get("axis").cloned().unwrap_or_default();
        cols.push(("actuator_torque_n_m".into(), torque));
        cols.push(("coupling_torque_n_m".into(), coupling));
        // The one-axis twin's true position: the run without the coupling.
        let one_axis = twin.column("true_pos").map(<[f64]>::to_vec);
        cols.push(("true_pos_one_axis".into(), one_axis.unwrap_or_default()));
        logs.push(fmscope_ingest::RunLog::from_columns(axis, meta, cols)?);
    }
    fmscope_ingest::write(out, &logs).with_context(|| format!("writing {}", out.display()))?;
    eprintln!(
        "wrote 3 axes × {n} samples ({:.3} s at {} Hz) to {}",
        (n - 1) as f64 / models[0].controller.rate_hz,
        models[0].controller.rate_hz,
        out.display()
    );
    Ok(())
}

#[cfg(not(feature = "mujoco"))]
fn gimbal(_: &Path, _: &str, _: Option<f64>, _: &Path) -> anyhow::Result<()> {
    anyhow::bail!(
        "--gimbal: this fmscope was built without MuJoCo; run scripts/setup, then build it with `cargo build --release -p fmscope-cli --features mujoco`"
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
    use fmscope_ingest::live::{Pace, Sender, SenderOptions};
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
        let log = fmscope_ingest::RunLog::from_columns(
            axis,
            meta,
            names.into_iter().zip(columns).collect(),
        )?;
        fmscope_ingest::write(out, &[log]).with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote the same {sent} samples to {}", out.display());
    }
    Ok(())
}

/// The demand columns of a log, for `replay FILE`.
fn read_demand(path: &Path) -> anyhow::Result<SampledDemand> {
    let log =
        fmscope_ingest::read(path, None).with_context(|| format!("replay {}", path.display()))?;
    let get = |name: &str| log.column(name).map(<[f64]>::to_vec);
    Ok(SampledDemand {
        t_s: log.t_s().to_vec(),
        pos_deg: get("demand_pos")
            .with_context(|| format!("replay {}: no `demand_pos` column", path.display()))?,
        vel_deg_s: get("demand_vel"),
        acc_deg_s2: get("demand_acc"),
    })
}
