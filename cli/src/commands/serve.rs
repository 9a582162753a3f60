//! `fmscope serve [--data-dir DIR] [--listen 127.0.0.1:8080]`: the service
//! (`fmscope_service`), and `fmscope serve token create --data-dir DIR
//! --scope read|write`, which prints a new token once.

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    pub command: Option<Sub>,
    /// Where the catalog and the files live (created on first start).
    #[arg(long, value_name = "DIR", default_value = "fmscope-data")]
    pub data_dir: PathBuf,
    /// Address to listen on: loopback unless told otherwise (port 0 picks a free one).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: SocketAddr,
    /// Largest upload accepted [MB].
    #[arg(long, value_name = "MB", default_value_t = 256)]
    pub max_upload_mb: u64,
    /// Requests per second from one client address (bursts of twice that).
    #[arg(long, value_name = "N", default_value_t = 200.0)]
    pub rate_limit: f64,
    /// Job worker threads.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub workers: usize,
    /// Every read needs a token too (writes always need a write token).
    #[arg(long)]
    pub private: bool,
    /// The rerun web viewer that the view links open (`rerun --web-viewer
    /// --bind 127.0.0.1 --web-viewer-port 9090` serves one there).
    #[arg(long, value_name = "URL", default_value = "http://127.0.0.1:9090")]
    pub web_viewer: String,
    /// This server's address as browsers reach it (default: http:// + --listen).
    #[arg(long, value_name = "URL")]
    pub public_url: Option<String>,
}

#[derive(clap::Subcommand, Debug)]
pub enum Sub {
    /// Manage access tokens.
    Token {
        #[command(subcommand)]
        command: TokenSub,
    },
}

#[derive(clap::Subcommand, Debug)]
pub enum TokenSub {
    /// Create a token and print it (once: only its hash is stored).
    Create {
        /// The data directory of the server.
        #[arg(long, value_name = "DIR", default_value = "fmscope-data")]
        data_dir: PathBuf,
        /// `read` (every GET) or `write` (also uploads, models and jobs).
        #[arg(long, value_parser = ["read", "write"])]
        scope: String,
    },
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if let Some(Sub::Token {
        command: TokenSub::Create { data_dir, scope },
    }) = a.command
    {
        let scope = fmscope_service::Scope::parse(&scope).expect("clap checked it");
        let token = fmscope_service::create_token(&data_dir, scope)?;
        println!("{token}");
        return Ok(());
    }
    let config = fmscope_service::Config {
        data_dir: a.data_dir,
        listen: a.listen,
        max_upload_bytes: a.max_upload_mb << 20,
        rate_per_s: a.rate_limit,
        workers: a.workers.max(1),
        private: a.private,
        web_viewer: a.web_viewer,
        public_url: a.public_url,
    };
    let dir = config.data_dir.display().to_string();
    fmscope_service::serve(config, |addr| {
        println!("fmscope serve: listening on http://{addr} (data in {dir})");
        let _ = std::io::stdout().flush();
    })
}
