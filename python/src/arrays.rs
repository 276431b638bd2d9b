//! The library's arrays as NumPy arrays (copies: the library's own layouts are arrays of
//! small fixed arrays, which NumPy takes as one contiguous block).

use markerskin::clean::rigid::HeadTrack;
use markerskin::mocap::Take;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;

/// A take's samples as float64 [frames, markers, 3].
pub fn take_positions<'py>(py: Python<'py>, take: &Take) -> Bound<'py, PyArray3<f64>> {
    let flat: Vec<f64> = take.samples().iter().flatten().copied().collect();
    reshape3(py, flat, [take.frames(), take.markers(), 3])
}

/// Rows of `N` floats as [rows, N].
pub fn rows<'py, T: numpy::Element + Copy, const N: usize>(
    py: Python<'py>,
    rows: &[[T; N]],
) -> Bound<'py, PyArray2<T>> {
    let flat: Vec<T> = rows.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat)
        .reshape([rows.len(), N])
        .expect("rows × N elements reshape to [rows, N]")
}

/// A flat vector as a 3-D array of `shape` (its length is the shape's product).
pub fn reshape3<'py, T: numpy::Element>(
    py: Python<'py>,
    flat: Vec<T>,
    shape: [usize; 3],
) -> Bound<'py, PyArray3<T>> {
    PyArray1::from_vec(py, flat)
        .reshape(shape)
        .expect("the caller's length is the shape's product")
}

/// The head track's rotations, [frames, 4], NaN where unposed.
pub fn head_rotations<'py>(py: Python<'py>, t: &HeadTrack) -> Bound<'py, PyArray2<f64>> {
    let r: Vec<[f64; 4]> = t
        .frames
        .iter()
        .map(|f| f.map_or([f64::NAN; 4], |p| p.rotation.to_array()))
        .collect();
    rows(py, &r)
}

/// The head track's translations, [frames, 3], NaN where unposed.
pub fn head_translations<'py>(py: Python<'py>, t: &HeadTrack) -> Bound<'py, PyArray2<f64>> {
    let r: Vec<[f64; 3]> = t
        .frames
        .iter()
        .map(|f| f.map_or([f64::NAN; 3], |p| p.translation.to_array()))
        .collect();
    rows(py, &r)
}

/// A JSON text as Python objects (dicts, lists, numbers), through the standard `json` module.
pub fn json_to_python(py: Python<'_>, text: &str) -> PyResult<Py<PyAny>> {
    let json = py.import("json")?;
    Ok(json.call_method1("loads", (text,))?.unbind())
}
