//! markerskin: projects facial motion capture directly onto arbitrary 3D faces
//! (K. Legde, *Projecting Motion Capture*, 2020). See ARCHITECTURE.md for the module graph.
//!
//! Stages, in the order data flows: [`mocap`] (takes in and out), [`markerset`] (layouts and
//! correspondences), [`clean`] (raw takes to clean ones), [`mesh`] (meshes in, topology),
//! [`register`] (a whole correspondence from six landmarks), [`retarget`] (markers onto the
//! mesh), [`bind`] (skinning weights), [`deform`] (per-frame work, CPU and GPU), [`wrinkle`]
//! (compression-driven normal maps), [`render`] and [`experiment`] (stimuli in batches),
//! [`export`] (glTF, .npy), [`fidelity`] (the chain against a known truth), [`rig`]
//! (blendshape rigs), [`live`] (marker frames over UDP). [`gpu`] owns the wgpu device,
//! [`sparse`] the sparse Cholesky, [`picture`] what each stage draws; `cli` is the
//! command-line edge.
//!
//! Features: `cli` (default) builds the `markerskin` command and brings clap, indicatif,
//! anyhow, winit (the viewer's window) and libc (SIGPIPE's default); the library needs none
//! of them (`default-features = false`). `test-support` compiles in fault injection
//! (`MARKERSKIN_INJECT_FAULT`) for the fault tests and the fuzz targets' entry points
//! (`fuzzing`), for the tests and `fuzz/`, which turn it on themselves.

pub mod bind;
pub mod clean;
#[cfg(feature = "cli")]
#[doc(hidden)]
pub mod cli;
pub mod defaults;
pub mod deform;
pub mod error;
pub mod experiment;
pub mod export;
pub mod face_frame;
pub mod fidelity;
// The fuzz targets' entry points: test scaffolding, compiled in only for the tests and `fuzz/`.
#[cfg(feature = "test-support")]
#[doc(hidden)]
pub mod fuzzing;
pub mod gpu;
pub mod io;
pub mod live;
pub mod markerset;
pub mod mesh;
pub mod mocap;
pub mod picture;
pub mod register;
pub mod render;
pub mod retarget;
pub mod rig;
pub mod shaders;
pub mod sparse;
pub mod wrinkle;

pub use error::{Error, GpuFault, Result};
