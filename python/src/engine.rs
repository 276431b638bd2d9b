//! Meshes, the retarget and bind stages, and the deformation engine, as Python objects.

use crate::{arrays, marker_set, run, Take};
use markerskin::deform::frames::{frame_batch, head_rig, HeadRig};
use markerskin::deform::RunOptions;
use markerskin::gpu::{Engine as RustEngine, EnginePreference};
use markerskin::mesh::topology::Topology;
use numpy::PyArray2;
use pyo3::prelude::*;
use std::path::PathBuf;

/// The engine preference of `gpu`: the GPU or an error, or the CPU reference path.
pub fn preference(gpu: bool) -> EnginePreference {
    if gpu {
        EnginePreference::Gpu
    } else {
        EnginePreference::Cpu
    }
}

/// A library enum by its kebab-case name, as the CLI and the files spell it.
fn named<T: serde::de::DeserializeOwned>(what: &str, name: &str) -> PyResult<T> {
    serde_json::from_value(serde_json::Value::String(name.into())).map_err(|e| {
        // serde names the choices: "unknown variant `x`, expected one of `a`, `b`".
        let text = e.to_string();
        let choices = text
            .split_once("expected ")
            .map_or(String::new(), |(_, c)| format!(" (expected {c})"));
        Python::attach(|py| {
            crate::py_error(
                py,
                markerskin::Error::invalid_field(
                    what,
                    what,
                    format!("{what} '{name}' is not one markerskin knows{choices}"),
                ),
            )
        })
    })
}

/// A triangle mesh in the file's vertex order, world space.
#[pyclass(module = "markerskin", frozen)]
pub struct Mesh {
    pub(crate) inner: markerskin::mesh::Mesh,
    pub(crate) path: PathBuf,
}

#[pymethods]
impl Mesh {
    /// Vertex positions, float32 [vertices, 3].
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        arrays::rows(py, &self.inner.positions)
    }
    /// Triangles as vertex indices, uint32 [triangles, 3].
    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<u32>> {
        arrays::rows(py, &self.inner.triangles)
    }
    /// Number of vertices.
    #[getter]
    fn vertex_count(&self) -> usize {
        self.inner.vertex_count()
    }
    /// The morph targets' names (empty without a rig).
    #[getter]
    fn morph_targets(&self) -> Vec<String> {
        self.inner
            .morph_targets
            .iter()
            .map(|t| t.name.clone())
            .collect()
    }
    fn __repr__(&self) -> String {
        format!(
            "Mesh('{}', {} vertices, {} triangles)",
            self.inner.name,
            self.inner.vertex_count(),
            self.inner.triangle_count()
        )
    }
}

/// The markers of a take placed on a mesh with the map that scales their motion (RETARGET.json).
#[pyclass(module = "markerskin", frozen)]
#[derive(Clone)]
pub struct Retarget {
    pub(crate) inner: markerskin::retarget::Retarget,
}

#[pymethods]
impl Retarget {
    /// The retargeted markers' names.
    #[getter]
    fn markers(&self) -> Vec<String> {
        self.inner.markers.iter().map(|m| m.name.clone()).collect()
    }
    /// The take frame the markers rest at.
    #[getter]
    fn rest_frame(&self) -> usize {
        self.inner.rest_frame()
    }
    /// Writes RETARGET.json, as the CLI does.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let r = &self.inner;
        run(py, || r.save(&path))
    }
    /// Reads a RETARGET.json.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Retarget> {
        let inner = run(py, || markerskin::retarget::Retarget::load(&path))?;
        Ok(Retarget { inner })
    }
}

/// The mesh bound to the retargeted markers (BINDING.bin).
#[pyclass(module = "markerskin", frozen)]
#[derive(Clone)]
pub struct Binding {
    pub(crate) inner: markerskin::bind::Binding,
}

#[pymethods]
impl Binding {
    /// The binding method's name.
    #[getter]
    fn method(&self) -> &'static str {
        self.inner.options.method.name()
    }
    /// The markers the influences index.
    #[getter]
    fn marker_names(&self) -> Vec<String> {
        self.inner.marker_names.clone()
    }
    /// Writes BINDING.bin, as the CLI does.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let b = &self.inner;
        run(py, || b.save(&path))
    }
    /// Reads a BINDING.bin.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Binding> {
        let inner = run(py, || markerskin::bind::Binding::load(&path))?;
        Ok(Binding { inner })
    }
}

/// Loads a mesh (.glb .gltf .obj); `node` names a glTF node.
#[pyfunction]
#[pyo3(signature = (path, node = None))]
fn load_mesh(py: Python<'_>, path: PathBuf, node: Option<String>) -> PyResult<Mesh> {
    let inner = run(py, || markerskin::mesh::load_mesh(&path, node.as_deref()))?;
    Ok(Mesh { inner, path })
}

fn retarget_options(
    kernel: Option<&str>,
    mode: Option<&str>,
    scaling: Option<&str>,
) -> PyResult<markerskin::retarget::RetargetOptions> {
    let mut o = markerskin::retarget::RetargetOptions::default();
    if let Some(k) = kernel {
        o.kernel = named("kernel", k)?;
    }
    if let Some(m) = mode {
        o.mode = named("mode", m)?;
    }
    if let Some(s) = scaling {
        o.scaling = named("scaling", s)?;
    }
    Ok(o)
}

/// The marker set named, else the correspondence's, as the CLI picks it.
fn set_of(
    named: Option<&str>,
    corr: &markerskin::markerset::Correspondence,
) -> markerskin::Result<markerskin::markerset::MarkerSet> {
    markerskin::markerset::MarkerSet::resolve(corr.markerset_to_use(named))
}

/// Places `take`'s markers on `mesh` by the correspondence file (RBF network, motion scaling).
#[pyfunction]
#[pyo3(signature = (take, mesh, correspondence, markerset = None, kernel = None, mode = None, scaling = None))]
#[allow(clippy::too_many_arguments)]
fn retarget(
    py: Python<'_>,
    take: &Take,
    mesh: &Mesh,
    correspondence: PathBuf,
    markerset: Option<&str>,
    kernel: Option<&str>,
    mode: Option<&str>,
    scaling: Option<&str>,
) -> PyResult<Retarget> {
    let opts = retarget_options(kernel, mode, scaling)?;
    let (t, m) = (&take.inner, mesh);
    let markerset = markerset.map(str::to_string);
    let inner = run(py, || {
        let corr = markerskin::markerset::Correspondence::load(&correspondence)?;
        let set = set_of(markerset.as_deref(), &corr)?;
        corr.validate(&correspondence, m.inner.vertex_count(), Some(&set))?;
        let mut r =
            markerskin::retarget::retarget(t, &m.inner, &corr, &correspondence, &set, &opts)?;
        r.mesh = m.path.display().to_string();
        Ok(r)
    })?;
    Ok(Retarget { inner })
}

/// Binds `mesh` to the markers of `retarget` (`method`: biharmonic, natural-neighbour, gauss,
/// gauss-voronoi or rig).
#[pyfunction]
#[pyo3(signature = (mesh, retarget, method = "biharmonic", k = 8, markerset = None))]
fn bind(
    py: Python<'_>,
    mesh: &Mesh,
    retarget: &Retarget,
    method: &str,
    k: usize,
    markerset: Option<&str>,
) -> PyResult<Binding> {
    let set = marker_set(markerset.unwrap_or(&retarget.inner.markerset))?;
    let opts = markerskin::bind::BindOptions {
        method: named("method", method)?,
        k,
        ..Default::default()
    };
    let (m, r) = (mesh, &retarget.inner);
    let inner = run(py, || {
        r.check_mesh(&m.inner, &markerskin::mesh::content_hash(&m.inner))?;
        let topo = Topology::new(&m.inner);
        let mut b = markerskin::bind::bind(&m.inner, &topo, r, &set, &opts)?;
        b.mesh = m.path.display().to_string();
        Ok(b)
    })?;
    Ok(Binding { inner })
}

/// The chain exactly as `animate` runs it on a raw labelled take: the head motion split off
/// (unless `split_head_motion` is False), gaps followed, retarget, bind. Returns (the take with
/// its head motion off, head track, retarget, binding).
#[pyfunction]
#[pyo3(signature = (mesh, take, correspondence, markerset = None, method = "biharmonic", split_head_motion = true))]
fn prepare(
    py: Python<'_>,
    mesh: &Mesh,
    take: &Take,
    correspondence: PathBuf,
    markerset: Option<&str>,
    method: &str,
    split_head_motion: bool,
) -> PyResult<(Take, crate::HeadTrack, Retarget, Binding)> {
    let method = named("method", method)?;
    let (m, t) = (mesh, &take.inner);
    let markerset = markerset.map(str::to_string);
    let p = run(py, || {
        let corr = markerskin::markerset::Correspondence::load(&correspondence)?;
        let set = set_of(markerset.as_deref(), &corr)?;
        corr.validate(&correspondence, m.inner.vertex_count(), Some(&set))?;
        let mut opts = markerskin::experiment::chain::ChainOptions {
            keep_take_as_is: !split_head_motion,
            ..Default::default()
        };
        opts.bind.method = method;
        let mut p = markerskin::experiment::chain::prepare(
            m.inner.clone(),
            t,
            &corr,
            &correspondence,
            &set,
            &opts,
        )?;
        p.retarget.mesh = m.path.display().to_string();
        p.binding.mesh = m.path.display().to_string();
        Ok(p)
    })?;
    Ok((
        Take { inner: p.take },
        crate::HeadTrack { inner: p.head },
        Retarget { inner: p.retarget },
        Binding { inner: p.binding },
    ))
}

/// Deforms a mesh by its binding, frame by frame: on the GPU (WGSL compute) or the CPU
/// reference path, which agree to 1e-5 relative.
#[pyclass(module = "markerskin")]
pub struct Engine {
    mesh: markerskin::mesh::Mesh,
    topo: Topology,
    binding: markerskin::bind::Binding,
    retarget: markerskin::retarget::Retarget,
    rig: HeadRig,
    device: RustEngine,
    /// Locked for each call: calls on one engine from several threads wait their turn (the
    /// lock is taken with the GIL released).
    gpu: std::sync::Mutex<Option<markerskin::deform::engine::DeformEngine>>,
}

#[pymethods]
impl Engine {
    /// `gpu`: the GPU (an error when no adapter opens) or the CPU reference path.
    #[new]
    #[pyo3(signature = (mesh, binding, retarget, gpu = true, markerset = None))]
    fn new(
        py: Python<'_>,
        mesh: &Mesh,
        binding: &Binding,
        retarget: &Retarget,
        gpu: bool,
        markerset: Option<&str>,
    ) -> PyResult<Engine> {
        let (m, b, r) = (&mesh.inner, &binding.inner, &retarget.inner);
        // The retarget records its set by name: a set read from a file is named again here.
        let set = marker_set(markerset.unwrap_or(&r.markerset))?;
        run(py, || {
            let hash = markerskin::mesh::content_hash(m);
            b.check_mesh(m, &hash)?;
            r.check_mesh(m, &hash)?;
            let rig = head_rig(m, r, &set);
            let topo = Topology::new(m);
            let device = RustEngine::select(preference(gpu))?;
            let engine = match &device {
                RustEngine::Gpu(ctx) => Some(markerskin::deform::engine::DeformEngine::new(
                    ctx,
                    &markerskin::deform::engine::MeshSetup {
                        mesh: m,
                        topology: &topo,
                        influences: &b.influences,
                        rig: &rig,
                        marker_count: b.marker_names.len(),
                        marker_rest: &[],
                        pairs: &[],
                    },
                )?),
                RustEngine::Cpu => None,
            };
            Ok(Engine {
                mesh: m.clone(),
                topo,
                binding: b.clone(),
                retarget: r.clone(),
                rig,
                device,
                gpu: std::sync::Mutex::new(engine),
            })
        })
    }

    /// Whether the GPU runs the frames.
    #[getter]
    fn gpu(&self) -> bool {
        matches!(self.device, RustEngine::Gpu(_))
    }

    /// Positions of `frames` of `take` (default every frame) as float32 [frames, vertices, 3];
    /// with `normals`, a tuple (positions, normals), both [frames, vertices, 3].
    #[pyo3(signature = (take, frames = None, head_track = None, amplify = 1.0, head_motion = true, normals = false))]
    #[allow(clippy::too_many_arguments)]
    fn deform<'py>(
        &self,
        py: Python<'py>,
        take: &Take,
        frames: Option<Vec<i64>>,
        head_track: Option<&crate::HeadTrack>,
        amplify: f32,
        head_motion: bool,
        normals: bool,
    ) -> PyResult<Py<PyAny>> {
        // Taken as signed, so a negative frame is this module's error, not Python's overflow.
        let keys: Vec<usize> = match frames {
            Some(f) => f
                .into_iter()
                .map(|k| {
                    usize::try_from(k).map_err(|_| {
                        crate::MarkerskinError::new_err(format!(
                            "frames: {k} is not a frame of the take (0…{})",
                            take.inner.frames().saturating_sub(1)
                        ))
                    })
                })
                .collect::<PyResult<_>>()?,
            None => (0..take.inner.frames()).collect(),
        };
        let (t, track) = (&take.inner, head_track.map(|h| &h.inner));
        let opts = RunOptions {
            amplify,
            head_motion,
            normals,
        };
        let v = self.mesh.vertex_count();
        let this = self;
        let (positions, normal_out) = run(py, || this.frames(t, &keys, track, opts))?;
        // The flat buffers the deformation wrote become the arrays' own storage: no copy.
        let shape = [keys.len(), v, 3];
        let p = arrays::reshape3(py, positions, shape);
        if normals {
            let n = arrays::reshape3(py, normal_out, shape);
            Ok((p, n).into_pyobject(py)?.into_any().unbind())
        } else {
            Ok(p.into_any().unbind())
        }
    }

    /// Seconds the Rust work of `deform` takes alone (marker mapping and deformation, no
    /// array conversion): what the binding layer's own cost is measured against.
    #[pyo3(signature = (take, head_track = None, amplify = 1.0, head_motion = true))]
    fn _rust_seconds(
        &self,
        py: Python<'_>,
        take: &Take,
        head_track: Option<&crate::HeadTrack>,
        amplify: f32,
        head_motion: bool,
    ) -> PyResult<f64> {
        let keys: Vec<usize> = (0..take.inner.frames()).collect();
        let (t, track) = (&take.inner, head_track.map(|h| &h.inner));
        let opts = RunOptions::positions(amplify, head_motion);
        let this = self;
        run(py, || {
            let started = std::time::Instant::now();
            this.frames(t, &keys, track, opts)?;
            Ok(started.elapsed().as_secs_f64())
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "Engine({} vertices, {} binding, {})",
            self.mesh.vertex_count(),
            self.binding.options.method.name(),
            match &self.device {
                RustEngine::Gpu(ctx) => format!("gpu: {}", ctx.report.name),
                RustEngine::Cpu => "cpu".into(),
            }
        )
    }
}

impl Engine {
    /// Positions (and normals when asked) of every frame of `keys`, frame-major, as flat
    /// xyz floats (the layout NumPy takes as it is).
    fn frames(
        &self,
        take: &markerskin::mocap::Take,
        keys: &[usize],
        track: Option<&markerskin::clean::rigid::HeadTrack>,
        opts: RunOptions,
    ) -> markerskin::Result<(Vec<f32>, Vec<f32>)> {
        opts.validate()?;
        let batch = frame_batch(
            take,
            &self.retarget,
            &self.binding.marker_names,
            track,
            keys.iter().copied(),
        )?;
        let v = self.mesh.vertex_count();
        let mut flat = vec![0.0f32; batch.frames() * v * 3];
        let mut normals_flat = Vec::new();
        let positions: &mut [[f32; 3]] = bytemuck::cast_slice_mut(&mut flat);
        let mut gpu = self.gpu.lock().unwrap_or_else(|e| e.into_inner());
        match (&self.device, gpu.as_mut()) {
            (RustEngine::Gpu(ctx), Some(engine)) => {
                let mut first = 0;
                while first < batch.frames() {
                    let part = batch.slice(first..(first + engine.capacity()).min(batch.frames()));
                    engine.run(ctx, &part, opts)?;
                    let out = engine.read(ctx, opts.normals)?;
                    positions[first * v..(first + part.frames()) * v]
                        .copy_from_slice(&out.positions);
                    normals_flat.extend(out.normals.iter().flatten());
                    first += part.frames();
                }
            }
            _ => {
                markerskin::deform::cpu::positions(
                    &self.mesh.positions,
                    &self.binding.influences,
                    &self.rig,
                    &batch,
                    opts,
                    positions,
                );
                if opts.normals {
                    normals_flat = vec![0.0f32; positions.len() * 3];
                    let normals: &mut [[f32; 3]] = bytemuck::cast_slice_mut(&mut normals_flat);
                    let mut tangents = vec![[0.0f32; 4]; v];
                    let mut prepared =
                        markerskin::deform::normals::Normals::new(&self.mesh, &self.topo);
                    for (p, n) in positions.chunks_exact(v).zip(normals.chunks_exact_mut(v)) {
                        prepared.frame(p, n, &mut tangents);
                    }
                }
            }
        }
        Ok((flat, normals_flat))
    }
}

/// Adds this file's functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(retarget, m)?)?;
    m.add_function(wrap_pyfunction!(bind, m)?)?;
    m.add_function(wrap_pyfunction!(prepare, m)?)?;
    Ok(())
}
