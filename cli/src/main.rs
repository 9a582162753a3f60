//! `fmscope`: the command line, thin glue over the library crates.

mod commands;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "fmscope",
    version,
    about = "Data logging and replay analysis for hydraulic flight motion simulators"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show the signals, rates, time span, metadata and warnings of a log.
    Inspect(commands::inspect::Args),
    /// Capture the table's UDP telemetry into a chunked MCAP file.
    Log(commands::log::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Inspect(a) => commands::inspect::run(a),
        Command::Log(a) => commands::log::run(a),
    }
}
