//! `fmscope model`: print the documented default model, or check a file.

use anyhow::Context;
use fmscope_plant::Model;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print the documented default model.
    #[arg(long, conflicts_with = "check")]
    pub default: bool,
    /// Controller structure of the default model.
    #[arg(long, value_name = "S", default_value = "pressure_rate")]
    pub structure: String,
    /// Effects switched on, comma-separated (exactly these; default: none).
    #[arg(long, value_name = "a,b,...", value_delimiter = ',')]
    pub effects: Vec<String>,
    /// Mark the uncertain datasheet parameters free, with bounds a test
    /// engineer would choose (valve flow and leakage, bulk modulus,
    /// inertia, viscous friction, the structure's gains, the dither), so
    /// that `fmscope fit` can start from the printed file.
    #[arg(long, requires = "default")]
    pub free: bool,
    /// Validate a model file and print it back normalised.
    #[arg(long, value_name = "FILE")]
    pub check: Option<std::path::PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let model = match &a.check {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading model file {}", path.display()))?;
            Model::from_toml(&text).with_context(|| format!("in {}", path.display()))?
        }
        None if a.default => {
            let effects: Vec<&str> = a.effects.iter().map(String::as_str).collect();
            let mut m = Model::default_with(&a.structure, &effects)?;
            if a.free {
                m.fit.free = m.datasheet_free();
                m.validate()?;
            }
            m
        }
        None => anyhow::bail!("say --default (print the default model) or --check FILE"),
    };
    print!("{}{}", fmscope_plant::MODEL_FILE_HEADER, model.to_toml());
    Ok(())
}
