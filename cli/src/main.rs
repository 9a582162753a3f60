//! `fmscope`: the command line. Glue only — every capability lives in the
//! library crates (plant, ingest, analysis, viewer); one file per subcommand.

use clap::{Parser, Subcommand};

mod commands;

/// Data logging and replay analysis for hydraulic flight motion simulators.
#[derive(Parser)]
#[command(name = "fmscope", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The whole story on the embedded defaults: the seed's standard test
    /// set on the simulated axis, with its metrics.
    Demo(commands::demo::Args),
    /// Which physical effect is the model missing? Add each, refit, score
    /// on held-out logs, rank.
    Diagnose(commands::diagnose::Args),
    /// Fit the model's free parameters to logs, subsystem by subsystem.
    Fit(commands::fit::Args),
    /// Show the signals, rates, time span, metadata and warnings of a log.
    Inspect(commands::inspect::Args),
    /// Capture the table's UDP telemetry into a chunked MCAP file.
    Log(commands::log::Args),
    /// The seed's performance measures of test-run logs.
    Metrics(commands::metrics::Args),
    /// The load of a model file as MJCF (MuJoCo's model format): inertia,
    /// friction, stops, the two-inertia resonance, a torque actuator.
    Mjcf(commands::mjcf::Args),
    /// Print a model file (the documented default, or a checked copy of one).
    Model(commands::model::Args),
    /// Stream a logged run to a rerun viewer at its recorded pace, with the
    /// models simulated alongside.
    Replay(commands::replay::Args),
    /// The service: upload logs, validate, diagnose and view them over HTTP.
    Serve(commands::serve::Args),
    /// Run a test procedure on the simulated axis and write the log.
    Simulate(commands::simulate::Args),
    /// Valve stiction over months of runs of one table: each run's estimate,
    /// the trend, change points, an alert and when to change the valve.
    Trend(commands::trend::Args),
    /// Compare the model with logs subsystem by subsystem: fit and where it fails.
    Validate(commands::validate::Args),
    /// See it in rerun: the runs, each model against the measurement
    /// subsystem by subsystem, residuals, where it fails, the measures.
    View(commands::view::Args),
}

fn main() -> std::process::ExitCode {
    // `fmscope ... | head` ends quietly, as command-line tools do, instead
    // of panicking on a closed pipe.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any
    // thread starts has no other effect on the process.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => commands::demo::run(a),
        Command::Diagnose(a) => commands::diagnose::run(a),
        Command::Fit(a) => commands::fit::run(a),
        Command::Inspect(a) => commands::inspect::run(a),
        Command::Log(a) => commands::log::run(a),
        Command::Metrics(a) => commands::metrics::run(a),
        Command::Mjcf(a) => commands::mjcf::run(a),
        Command::Model(a) => commands::model::run(a),
        Command::Replay(a) => commands::replay::run(a),
        Command::Serve(a) => commands::serve::run(a),
        Command::Simulate(a) => commands::simulate::run(a),
        Command::Trend(a) => commands::trend::run(a),
        Command::Validate(a) => commands::validate::run(a),
        Command::View(a) => commands::view::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
