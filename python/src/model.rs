//! `fmscope.Model`: a model file in memory, the way the CLI's `--model`,
//! `--structure`, `--effect` and `--set` build one.

use std::path::PathBuf;

use anyhow::Context;
use fmscope_plant::{FreeParam, Model};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{IntoPy, ModelFile, glue};

/// The header `fmscope model` prints above a model file.
pub const HEADER: &str = fmscope_plant::MODEL_FILE_HEADER;

/// A simulated axis: controller, valve, actuator, load, sensors, the
/// effects switched on and the parameters a fit may change.
///
/// Methods that change the model (`set`, `effect_on`, `effect_off`,
/// `set_free`, `unfree`, `free_datasheet`) change it in place, check it as
/// the CLI checks a model file, and return it, so that calls chain; take a
/// `copy()` first to keep the original.
#[pyclass(module = "fmscope._fmscope", name = "Model", from_py_object)]
#[derive(Clone)]
pub struct PyModel {
    pub model: Model,
    /// The label plots and recordings show (a file's stem, or `default`).
    #[pyo3(get, set)]
    pub name: String,
}

/// Text of a Python scalar as `--set PATH=VALUE` takes it.
fn raw_value(value: &Bound<'_, PyAny>) -> PyResult<String> {
    if value.is_instance_of::<pyo3::types::PyBool>() {
        return Ok(value.extract::<bool>()?.to_string());
    }
    if value.is_instance_of::<pyo3::types::PyInt>() {
        return Ok(value.extract::<i128>()?.to_string());
    }
    if let Ok(v) = value.extract::<f64>() {
        // `{:?}` round-trips every f64 exactly.
        return Ok(format!("{v:?}"));
    }
    value.extract::<String>()
}

impl PyModel {
    /// Re-parse with overrides and effects, exactly as the CLI's
    /// `--set` / `--effect` do, keeping the model unchanged on error.
    fn rebuild(&mut self, sets: &[(String, String)], effects: &[String]) -> PyResult<()> {
        self.model = Model::from_toml_with(&self.model.to_toml(), sets, effects).py_err()?;
        Ok(())
    }

    /// A model read from `path` as `--model PATH` reads it.
    pub fn read(path: &std::path::Path) -> anyhow::Result<PyModel> {
        let text = std::fs::read_to_string(path)
            .map_err(anyhow::Error::from)
            .context(ModelFile(path.display().to_string()))?;
        let model = Model::from_toml_with(&text, &[], &[])
            .with_context(|| format!("in {}", path.display()))?;
        Ok(PyModel {
            model,
            name: fmscope_viewer::entity_key(&path.display().to_string()),
        })
    }
}

#[pymethods]
impl PyModel {
    /// The model in the TOML file `path` (`fmscope ... --model PATH`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyModel> {
        PyModel::read(&path).py_err()
    }

    /// The documented default axis (`fmscope model --default`): the
    /// `pressure_rate` structure with the orifice law on. `structure` picks
    /// another controller structure (displacement, displacement_pressure,
    /// pressure_rate, pressure_rate_ff); `effects` lists exactly the
    /// effects switched on (default: `["orifice_nonlinearity"]`); with
    /// `free=True` the uncertain datasheet parameters are free for a fit
    /// (`--free`).
    #[staticmethod]
    #[pyo3(signature = (structure="pressure_rate", effects=None, free=false))]
    fn default(structure: &str, effects: Option<Vec<String>>, free: bool) -> PyResult<PyModel> {
        let effects = effects.unwrap_or_else(|| vec!["orifice_nonlinearity".into()]);
        let names: Vec<&str> = effects.iter().map(String::as_str).collect();
        let mut m = Model::default_with(structure, &names).py_err()?;
        if free {
            m.fit.free = m.datasheet_free();
            m.validate().py_err()?;
        }
        Ok(PyModel {
            model: m,
            name: "default".into(),
        })
    }

    /// A model from TOML text, checked as a model file is.
    #[staticmethod]
    #[pyo3(signature = (text, name="model"))]
    fn from_toml(text: &str, name: &str) -> PyResult<PyModel> {
        let model = Model::from_toml_with(text, &[], &[])
            .context("in the model text")
            .py_err()?;
        Ok(PyModel {
            model,
            name: name.into(),
        })
    }

    /// The model as TOML, as `fmscope model` prints it.
    fn to_toml(&self) -> String {
        format!("{HEADER}{}", self.model.to_toml())
    }

    /// Write the model file to `path` (what `--model` reads back).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        std::fs::write(&path, self.to_toml())
            .with_context(|| format!("writing {}", path.display()))
            .py_err()
    }

    /// The number at a dotted parameter path, e.g. `load.inertia_kg_m2`.
    fn get(&self, path: &str) -> PyResult<f64> {
        self.model.param(path).py_err()
    }

    /// Set the parameter at a dotted path (`--set PATH=VALUE`), e.g.
    /// `set("load.inertia_kg_m2", 2.0)` or
    /// `set("effects.valve_stiction.form", "two_parameter")`.
    fn set<'py>(
        mut slf: PyRefMut<'py, Self>,
        path: &str,
        value: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let raw = raw_value(value)?;
        slf.rebuild(&[(path.to_string(), raw)], &[])?;
        Ok(slf)
    }

    /// The effects switched on, by catalogue name.
    #[getter]
    fn effects(&self) -> Vec<&'static str> {
        self.model.effects.iter().map(|e| e.name()).collect()
    }

    /// Switch an effect on with its default parameters (`--effect NAME`),
    /// then set any of its parameters given as keywords
    /// (`effect_on("valve_stiction", static_frac=0.02)`).
    #[pyo3(signature = (name, **params))]
    fn effect_on<'py>(
        mut slf: PyRefMut<'py, Self>,
        name: &str,
        params: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let mut sets = Vec::new();
        if let Some(p) = params {
            for (k, v) in p.iter() {
                sets.push((
                    format!("effects.{name}.{}", k.extract::<String>()?),
                    raw_value(&v)?,
                ));
            }
        }
        slf.rebuild(&sets, &[name.to_string()])?;
        Ok(slf)
    }

    /// Switch an effect off (and drop the free parameters that were its own).
    fn effect_off<'py>(mut slf: PyRefMut<'py, Self>, name: &str) -> PyResult<PyRefMut<'py, Self>> {
        if slf.model.effect(name).is_none() {
            let on = slf.effects().join(", ");
            return glue(
                "UnknownNameError",
                format!(
                    "effect `{name}` is not on in this model (effects on: {})",
                    if on.is_empty() { "none" } else { &on }
                ),
            )
            .py_err();
        }
        let prefix = format!("effects.{name}.");
        let mut m = slf.model.clone();
        m.effects.retain(|e| e.name() != name);
        m.fit.free.retain(|f| !f.path.starts_with(&prefix));
        m.validate().py_err()?;
        slf.model = m;
        Ok(slf)
    }

    /// The free parameters of a fit (`[[fit.free]]`): dicts of path, min, max.
    #[getter]
    fn free<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for f in &self.model.fit.free {
            let d = PyDict::new(py);
            d.set_item("path", &f.path)?;
            d.set_item("min", f.min)?;
            d.set_item("max", f.max)?;
            out.append(d)?;
        }
        Ok(out)
    }

    /// Make the parameter at `path` free for a fit within [min, max]
    /// (replacing its bounds if it is free already).
    fn set_free<'py>(
        mut slf: PyRefMut<'py, Self>,
        path: &str,
        min: f64,
        max: f64,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let mut m = slf.model.clone();
        m.fit.free.retain(|f| f.path != path);
        m.fit.free.push(FreeParam {
            path: path.into(),
            min,
            max,
        });
        m.validate().py_err()?;
        slf.model = m;
        Ok(slf)
    }

    /// Fix a free parameter at its value.
    fn unfree<'py>(mut slf: PyRefMut<'py, Self>, path: &str) -> PyResult<PyRefMut<'py, Self>> {
        if !slf.model.fit.free.iter().any(|f| f.path == path) {
            return glue(
                "ParameterError",
                format!("{path} is not a free parameter of this model"),
            )
            .py_err();
        }
        slf.model.fit.free.retain(|f| f.path != path);
        Ok(slf)
    }

    /// Free the uncertain datasheet parameters with a test engineer's
    /// bounds (`fmscope model --default --free`), replacing the free list.
    fn free_datasheet<'py>(mut slf: PyRefMut<'py, Self>) -> PyResult<PyRefMut<'py, Self>> {
        let mut m = slf.model.clone();
        m.fit.free = m.datasheet_free();
        m.validate().py_err()?;
        slf.model = m;
        Ok(slf)
    }

    /// The runs the free parameters were last fitted on.
    #[getter]
    fn fitted_on(&self) -> Vec<String> {
        self.model.fit.fitted_on.clone()
    }

    /// The model as nested dicts (the TOML file's tables).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = serde_json::to_string(&self.model).expect("a model serialises");
        py.import("json")?.call_method1("loads", (json,))
    }

    /// An independent copy.
    fn copy(&self) -> PyModel {
        self.clone()
    }

    fn __copy__(&self) -> PyModel {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> PyModel {
        self.clone()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .extract::<PyRef<'_, PyModel>>()
            .is_ok_and(|o| o.model == self.model)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({:?}: {}, effects [{}], {} free parameter(s))",
            self.name,
            self.model.controller.structure.name(),
            self.effects().join(", "),
            self.model.fit.free.len()
        )
    }
}
