//! Frames across the boundary through the Arrow C stream interface
//! (`__arrow_c_stream__`, the PyCapsule protocol): Python polars and
//! pyarrow both take it, and it ties no Rust polars version to a Python
//! one (`pyo3-polars` does not build with pyo3 0.30).
//!
//! Out: the log's columns are handed over as they are (the Arrow buffers
//! are shared, not copied); Python polars imports them without a copy.
//! In: a frame's columns are read into the `Vec<f64>` the library takes
//! (one copy, the one the library's owned columns need).

use std::ffi::CStr;

use polars::prelude::{CompatLevel, DataFrame, DataType, PlSmallStr, Series};
use polars_arrow::array::{Array, StructArray};
use polars_arrow::datatypes::{ArrowDataType, Field};
use polars_arrow::ffi::{ArrowArrayStream, ArrowArrayStreamReader, export_iterator};
use pyo3::prelude::*;
use pyo3::types::{PyCapsule, PyCapsuleMethods};

use crate::errors::glue;

const STREAM: &CStr = c"arrow_array_stream";

/// A table ready to cross into Python: any Arrow consumer takes it
/// (`polars.DataFrame(obj)`, `pyarrow.table(obj)`), as often as it likes.
#[pyclass(module = "fmscope._fmscope", frozen)]
pub struct ArrowTable {
    frame: DataFrame,
}

impl ArrowTable {
    pub fn new(mut frame: DataFrame) -> Self {
        if frame.should_rechunk() {
            frame.rechunk_mut();
        }
        ArrowTable { frame }
    }
}

#[pymethods]
impl ArrowTable {
    /// The Arrow C stream of the table (one record batch, the columns as
    /// they are in memory).
    #[pyo3(signature = (requested_schema=None))]
    fn __arrow_c_stream__<'py>(
        &self,
        py: Python<'py>,
        requested_schema: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyCapsule>> {
        // The schema is ours to choose: float64 columns, as the log holds them.
        let _ = requested_schema;
        let compat = CompatLevel::newest();
        let fields: Vec<Field> = self
            .frame
            .columns()
            .iter()
            .map(|c| c.field().to_arrow(compat))
            .collect();
        let dtype = ArrowDataType::Struct(fields);
        let arrays = self.frame.rechunk_to_arrow(compat);
        let batch = StructArray::new(dtype.clone(), self.frame.height(), arrays, None);
        let one: Box<dyn Array> = Box::new(batch);
        let stream = export_iterator(
            Box::new(std::iter::once(Ok(one))),
            Field::new(PlSmallStr::EMPTY, dtype, false),
        );
        PyCapsule::new_with_value(py, stream, STREAM)
    }

    fn __len__(&self) -> usize {
        self.frame.height()
    }
}

/// One column of a table, as float64: a missing value is NaN and counted.
pub struct Column {
    pub name: String,
    pub values: Vec<f64>,
    pub missing: usize,
}

/// The columns of any object with `__arrow_c_stream__` (a polars or
/// pyarrow table) as float64, in order.
pub fn columns_of(obj: &Bound<'_, PyAny>) -> anyhow::Result<Vec<Column>> {
    if !obj.hasattr("__arrow_c_stream__").unwrap_or(false) {
        return glue(
            "FrameError",
            format!(
                "expected a table (a polars DataFrame, or anything with __arrow_c_stream__), got {}",
                obj.get_type()
                    .name()
                    .map_or("?".to_string(), |n| n.to_string())
            ),
        );
    }
    let capsule = obj
        .call_method0("__arrow_c_stream__")
        .map_err(|e| anyhow::anyhow!("__arrow_c_stream__ failed: {e}"))?;
    let capsule = capsule
        .cast::<PyCapsule>()
        .map_err(|_| anyhow::anyhow!("__arrow_c_stream__ did not return a PyCapsule"))?;
    let ptr = capsule
        .pointer_checked(Some(STREAM))
        .map_err(|e| anyhow::anyhow!("not an arrow_array_stream capsule: {e}"))?;
    // SAFETY: the capsule is named `arrow_array_stream`, so it points to an
    // ArrowArrayStream (the PyCapsule protocol); the stream is moved out and
    // the capsule's copy left released, as the protocol requires.
    let stream = unsafe {
        std::ptr::replace(
            ptr.as_ptr().cast::<ArrowArrayStream>(),
            ArrowArrayStream::empty(),
        )
    };
    // SAFETY: a stream from a conforming producer (polars, pyarrow).
    let mut reader = unsafe { ArrowArrayStreamReader::try_new(Box::new(stream)) }
        .map_err(|e| anyhow::anyhow!("reading the Arrow stream: {e}"))?;
    let ArrowDataType::Struct(fields) = reader.field().dtype.clone() else {
        return glue(
            "FrameError",
            "the Arrow stream is not a table (its type is not a struct of columns)",
        );
    };
    let mut out: Vec<Column> = fields
        .iter()
        .map(|f| Column {
            name: f.name.to_string(),
            values: Vec::new(),
            missing: 0,
        })
        .collect();
    // SAFETY: as above.
    while let Some(batch) = unsafe { reader.next() } {
        let batch = batch.map_err(|e| anyhow::anyhow!("reading the Arrow stream: {e}"))?;
        let Some(st) = batch.as_any().downcast_ref::<StructArray>() else {
            return glue("FrameError", "an Arrow batch is not a struct of columns");
        };
        for (col, arr) in out.iter_mut().zip(st.values()) {
            let name = col.name.clone();
            let s = Series::from_arrow(name.as_str().into(), arr.clone())
                .map_err(|e| anyhow::anyhow!("column `{name}`: {e}"))?;
            if !(s.dtype().is_primitive_numeric() || s.dtype().is_bool()) {
                return glue(
                    "FrameError",
                    format!(
                        "column `{name}`: not numeric ({}); a log's columns are numbers",
                        s.dtype()
                    ),
                );
            }
            let s = s
                .cast(&DataType::Float64)
                .map_err(|e| anyhow::anyhow!("column `{name}`: {e}"))?;
            let ca = s.f64().expect("cast to f64");
            col.missing += ca.null_count();
            col.values.extend(ca.iter().map(|v| v.unwrap_or(f64::NAN)));
        }
    }
    Ok(out)
}
