//! `import markerskin`: the library's stages as Python calls, with the library's own types and
//! NumPy arrays. Every call returns or raises `MarkerskinError` with the library's one-line
//! message; a panic inside is caught and raised as that error too, never unwinding into Python.

mod arrays;
mod engine;

use markerskin::clean::rigid::HeadTrack as RustHeadTrack;
use markerskin::clean::{clean_take, CleanOptions};
use markerskin::markerset::MarkerSet;
use markerskin::mocap::Take as RustTake;
use numpy::{PyArray2, PyArray3};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use std::path::PathBuf;

create_exception!(
    markerskin,
    MarkerskinError,
    PyException,
    "A markerskin error: bad input (naming the file and field), or a GPU fault."
);

/// Runs `f` with the GIL released, its error or panic raised as `MarkerskinError`.
pub(crate) fn run<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> markerskin::Result<T> + Send,
) -> PyResult<T> {
    let outcome = py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)));
    match outcome {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(py_error(py, e)),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(MarkerskinError::new_err(format!(
                "internal error (a bug): {what}"
            )))
        }
    }
}

/// `e` as a `MarkerskinError` whose `input` and `field` attributes name what an invalid input
/// named (the library's `Error::Invalid`; the class's own `None` otherwise), for matching.
pub(crate) fn py_error(py: Python<'_>, e: markerskin::Error) -> PyErr {
    let named = match &e {
        markerskin::Error::Invalid { input, field, .. } => Some((input.clone(), field.clone())),
        // A file's content: the file as the input, where in it as the field.
        markerskin::Error::Format { file, at, .. } => {
            Some((file.display().to_string(), Some(at.clone())))
        }
        _ => None,
    };
    let err = MarkerskinError::new_err(e.to_string());
    if let Some((input, field)) = named {
        let value = err.value(py);
        if let Err(set) = value
            .setattr("input", input)
            .and_then(|()| value.setattr("field", field))
        {
            return set;
        }
    }
    err
}

/// A marker set by preset name or TOML path.
pub(crate) fn marker_set(name: &str) -> PyResult<MarkerSet> {
    MarkerSet::resolve(name).map_err(|e| Python::attach(|py| py_error(py, e)))
}

/// A take: labelled marker trajectories in metres, NaN where a marker is missing.
#[pyclass(module = "markerskin", frozen)]
#[derive(Clone)]
pub struct Take {
    pub(crate) inner: RustTake,
}

#[pymethods]
impl Take {
    /// Positions as float64 [frames, markers, 3], metres, NaN missing (a copy).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        arrays::take_positions(py, &self.inner)
    }

    /// Marker labels, in column order.
    #[getter]
    fn labels(&self) -> Vec<String> {
        self.inner.labels.clone()
    }

    /// Frame rate, Hz.
    #[getter]
    fn rate_hz(&self) -> f64 {
        self.inner.rate_hz
    }

    /// Number of frames.
    #[getter]
    fn frames(&self) -> usize {
        self.inner.frames()
    }

    /// Writes the take as .c3d or .trc (by extension), atomically.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let take = &self.inner;
        run(py, || markerskin::mocap::write_take(take, &path))
    }

    fn __repr__(&self) -> String {
        format!(
            "Take({} markers, {} frames at {} Hz)",
            self.inner.markers(),
            self.inner.frames(),
            self.inner.rate_hz
        )
    }
}

/// The rigid head motion of a take, per frame (`p_f = R p_ref + t`, metres).
#[pyclass(module = "markerskin", frozen)]
#[derive(Clone)]
pub struct HeadTrack {
    pub(crate) inner: RustHeadTrack,
}

#[pymethods]
impl HeadTrack {
    /// Unit quaternions (x, y, z, w) as float64 [frames, 4], NaN where no pose was found.
    #[getter]
    fn rotations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::head_rotations(py, &self.inner)
    }

    /// Translations as float64 [frames, 3], metres, NaN where no pose was found.
    #[getter]
    fn translations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::head_translations(py, &self.inner)
    }

    /// The frame the poses are referred to.
    #[getter]
    fn reference_frame(&self) -> usize {
        self.inner.reference_frame
    }

    /// Writes the track as the CLI's head-track CSV.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let track = &self.inner;
        run(py, || {
            markerskin::clean::head_track_csv::write_head_track_csv(track, &path)
        })
    }

    /// Reads a head-track CSV.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<HeadTrack> {
        let inner = run(py, || {
            markerskin::clean::head_track_csv::read_head_track_csv(&path)
        })?;
        Ok(HeadTrack { inner })
    }

    fn __repr__(&self) -> String {
        format!("HeadTrack({} frames)", self.inner.frames.len())
    }
}

/// Reads a take (.c3d .trc .csv).
#[pyfunction]
fn read_take(py: Python<'_>, path: PathBuf) -> PyResult<Take> {
    let inner = run(py, || markerskin::mocap::read_take(&path))?;
    Ok(Take { inner })
}

/// Cleans a raw take for a marker set: merge, fill, label (against `reference`'s first complete
/// frame when given), low-pass, head motion off. Returns (clean take, head track or None,
/// report as a dict).
#[pyfunction]
#[pyo3(signature = (take, markerset = "animface41", reference = None))]
fn clean(
    py: Python<'_>,
    take: &Take,
    markerset: &str,
    reference: Option<&Take>,
) -> PyResult<(Take, Option<HeadTrack>, Py<PyAny>)> {
    let set = marker_set(markerset)?;
    let (raw, reference) = (&take.inner, reference.map(|r| &r.inner));
    let result = run(py, || {
        let reference = match reference {
            Some(r) => {
                let frame = r.first_complete_frame().ok_or_else(|| {
                    markerskin::Error::invalid("reference", "no frame has every marker")
                })?;
                Some(markerskin::clean::label::Reference::from_take_frame(
                    r, frame,
                )?)
            }
            None => None,
        };
        clean_take(raw, &set, reference.as_ref(), &CleanOptions::default())
    })?;
    let report = arrays::json_to_python(
        py,
        &serde_json::to_string(&result.report).unwrap_or_default(),
    )?;
    Ok((
        Take { inner: result.take },
        result.head_track.map(|inner| HeadTrack { inner }),
        report,
    ))
}

/// Renders an experiment (TOML spec) into `out_dir`; `shard` as "I/N" runs every Nth stimulus.
/// Returns the names rendered, and raises if any stimulus failed.
#[pyfunction]
#[pyo3(signature = (spec_path, out_dir, shard = None, gpu = true))]
fn render_experiment(
    py: Python<'_>,
    spec_path: PathBuf,
    out_dir: PathBuf,
    shard: Option<&str>,
    gpu: bool,
) -> PyResult<Vec<String>> {
    use markerskin::experiment::spec::{Experiment, Shard};
    let shard: Shard = match shard {
        Some(s) => s
            .parse()
            .map_err(|e: String| MarkerskinError::new_err(format!("shard '{s}': {e}")))?,
        None => Shard { index: 0, count: 1 },
    };
    let summary = run(py, || {
        let exp = Experiment::load(&spec_path)?;
        exp.validate(&spec_path)?;
        let preference = engine::preference(gpu);
        let mut engine = markerskin::gpu::Engine::select(preference)?;
        let progress = markerskin::experiment::progress::Lines;
        markerskin::experiment::batch::run_experiment(&exp, &out_dir, shard, &mut engine, &progress)
    })?;
    if let Some((name, e)) = summary.failed.first() {
        return Err(MarkerskinError::new_err(format!(
            "{} of the stimuli failed; {name}: {e}",
            summary.failed.len()
        )));
    }
    Ok(summary.rendered)
}

/// The folder the embedded default data is read from (`MARKERSKIN_DATA`, set by the package).
#[pyfunction]
fn asset(relative: &str) -> PathBuf {
    markerskin::defaults::asset(relative)
}

#[pymodule]
fn _markerskin(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("MarkerskinError", m.py().get_type::<MarkerskinError>())?;
    m.add_class::<Take>()?;
    m.add_class::<HeadTrack>()?;
    m.add_class::<engine::Mesh>()?;
    m.add_class::<engine::Retarget>()?;
    m.add_class::<engine::Binding>()?;
    m.add_class::<engine::Engine>()?;
    m.add_function(wrap_pyfunction!(read_take, m)?)?;
    m.add_function(wrap_pyfunction!(clean, m)?)?;
    m.add_function(wrap_pyfunction!(render_experiment, m)?)?;
    m.add_function(wrap_pyfunction!(asset, m)?)?;
    engine::register(m)?;
    Ok(())
}
