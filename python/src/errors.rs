//! Errors as Python exceptions: each kind of error of the library crates
//! has its own class (defined in `fmscope/errors.py`), carrying the same
//! message as the CLI prints after `error: ` and, as attributes, the file,
//! axis, signal or parameter path the error names.

use fmscope_analysis::AnalysisError;
use fmscope_ingest::IngestError;
use fmscope_plant::PlantError;
use fmscope_viewer::ViewerError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// An error the glue itself raises (the checks the CLI makes before it
/// calls a library function), with the Python class it maps to.
#[derive(Debug)]
pub struct Glue {
    pub kind: &'static str,
    pub message: String,
}

impl std::fmt::Display for Glue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Glue {}

/// `Err` of a glue error of class `kind`.
pub fn glue<T>(kind: &'static str, message: impl Into<String>) -> anyhow::Result<T> {
    Err(Glue {
        kind,
        message: message.into(),
    }
    .into())
}

/// Attributes of an exception: (name, value).
type Attrs = Vec<(&'static str, String)>;

fn ingest_kind(e: &IngestError) -> (&'static str, Attrs) {
    use IngestError as E;
    let f = |file: &String| vec![("file", file.clone())];
    match e {
        E::Io { file, .. } => ("LogFileError", f(file)),
        E::UnsupportedFormat { file } | E::UnrecognisedContent { file, .. } => {
            ("UnsupportedFormatError", f(file))
        }
        E::OneAxisOnly { file, .. } | E::Unwritable { file, .. } => ("LogWriteError", f(file)),
        E::MissingSignal {
            file, axis, signal, ..
        } => (
            "MissingSignalError",
            vec![
                ("file", file.clone()),
                ("axis", axis.clone()),
                ("signal", signal.to_string()),
            ],
        ),
        E::AxisNotFound { file, axis, .. } => (
            "AxisError",
            vec![("file", file.clone()), ("axis", axis.clone())],
        ),
        E::AxisRequired { file, .. } | E::NoAxis { file } => ("AxisError", f(file)),
        E::NonMonotonicTime { file, column, .. }
        | E::NonFinite { file, column, .. }
        | E::LengthMismatch { file, column, .. }
        | E::DuplicateColumn { file, column } => (
            "BadSampleError",
            vec![("file", file.clone()), ("signal", column.clone())],
        ),
        E::NoSamples { file, axis, .. } => (
            "CorruptLogError",
            vec![("file", file.clone()), ("axis", axis.clone())],
        ),
        E::BadMagic { file, .. }
        | E::Truncated { file, .. }
        | E::Malformed { file, .. }
        | E::UnknownEncoding { file, .. }
        | E::Parse { file, .. }
        | E::Mcap { file, .. }
        | E::Parquet { file, .. } => ("CorruptLogError", f(file)),
        E::Packet { .. } => ("CorruptLogError", vec![]),
    }
}

fn plant_kind(e: &PlantError) -> (&'static str, Attrs) {
    use PlantError as E;
    match e {
        E::Parse(_) => ("ModelParseError", vec![]),
        E::Range { key, .. } => ("ParameterError", vec![("path", key.clone())]),
        E::Override { path, .. } => ("ParameterError", vec![("path", path.clone())]),
        E::UnknownName { .. } | E::DuplicateEffect(_) => ("UnknownNameError", vec![]),
        E::Test { .. } => ("TestProcedureError", vec![]),
        E::Input { .. } | E::Diverged { .. } => ("SimulationError", vec![]),
    }
}

fn analysis_kind(e: &AnalysisError) -> (&'static str, Attrs) {
    use AnalysisError as E;
    match e {
        E::Plant(p) => plant_kind(p),
        E::Empty { signal } | E::NonFinite { signal, .. } => {
            ("SignalError", vec![("signal", signal.to_string())])
        }
        E::MissingChannel { name } => ("SignalError", vec![("signal", name.to_string())]),
        E::LengthMismatch { a, .. } => ("SignalError", vec![("signal", a.to_string())]),
        E::TimeNotIncreasing { .. } => ("SignalError", vec![("signal", "t".into())]),
        E::NonUniformSampling { .. } | E::TooShort { .. } => ("SignalError", vec![]),
        E::InvalidOption { .. } => ("OptionError", vec![]),
        E::Degenerate(_) => ("AnalysisError", vec![]),
        E::Fit { .. } => ("FitError", vec![]),
    }
}

fn viewer_kind(e: &ViewerError) -> (&'static str, Attrs) {
    match e {
        ViewerError::NoViewer { url, .. } | ViewerError::BadUrl { url } => {
            ("NoViewerError", vec![("url", url.clone())])
        }
        ViewerError::Io { path, .. } => ("ViewerError", vec![("file", path.clone())]),
        _ => ("ViewerError", vec![]),
    }
}

/// The class and attributes of an error: the first cause in the chain of
/// a kind fmscope knows.
fn classify(e: &anyhow::Error) -> (&'static str, Attrs) {
    for cause in e.chain() {
        if let Some(g) = cause.downcast_ref::<Glue>() {
            return (g.kind, vec![]);
        }
        // The refusals of the glue the CLI and the service share.
        if let Some(g) = cause.downcast_ref::<fmscope_glue::GlueError>() {
            return match g {
                fmscope_glue::GlueError::Fit(_) => ("FitError", vec![]),
                fmscope_glue::GlueError::UnusableRuns(_) => ("UnusableRunsError", vec![]),
                fmscope_glue::GlueError::Option(_) => ("OptionError", vec![]),
            };
        }
        if let Some(x) = cause.downcast_ref::<IngestError>() {
            return ingest_kind(x);
        }
        if let Some(x) = cause.downcast_ref::<PlantError>() {
            return plant_kind(x);
        }
        if let Some(x) = cause.downcast_ref::<AnalysisError>() {
            return analysis_kind(x);
        }
        if let Some(x) = cause.downcast_ref::<ViewerError>() {
            return viewer_kind(x);
        }
        if cause.downcast_ref::<std::io::Error>().is_some() {
            return ("FmscopeOSError", vec![]);
        }
    }
    ("FmscopeError", vec![])
}

/// Attributes the glue adds from its context (the model file a message
/// names).
#[derive(Debug)]
pub struct ModelFile(pub String);

impl std::fmt::Display for ModelFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "reading model file {}", self.0)
    }
}

/// The Python exception for `e`: its class from `fmscope.errors`, the
/// CLI's message (`{e:#}`: every context, outermost first) and the
/// attributes that name the file, axis, signal or parameter.
pub fn to_py(e: anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    let (mut kind, mut attrs) = classify(&e);
    // A model file that cannot be read: its own class, naming the file.
    if let Some(m) = e.downcast_ref::<ModelFile>() {
        if kind == "FmscopeOSError" {
            kind = "ModelFileError";
        }
        attrs.push(("file", m.0.clone()));
    }
    Python::attach(|py| match build(py, kind, &message, &attrs) {
        Ok(err) => err,
        Err(import_failed) => import_failed,
    })
}

fn build(py: Python<'_>, kind: &str, message: &str, attrs: &Attrs) -> PyResult<PyErr> {
    let module = py.import("fmscope.errors")?;
    let class = module.getattr(kind)?;
    let kwargs = PyDict::new(py);
    for (k, v) in attrs {
        kwargs.set_item(*k, v)?;
    }
    let exc = class.call((message,), Some(&kwargs))?;
    Ok(PyErr::from_value(exc))
}

/// `?` for anyhow results inside a `#[pyfunction]`.
pub trait IntoPy<T> {
    fn py_err(self) -> PyResult<T>;
}

impl<T, E: Into<anyhow::Error>> IntoPy<T> for Result<T, E> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(|e| to_py(e.into()))
    }
}
