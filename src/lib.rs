//! markerskin: projects facial motion capture directly onto arbitrary 3D faces
//! (K. Legde, *Projecting Motion Capture*, 2020). See ARCHITECTURE.md for the module graph.

pub mod error;
pub mod io;
pub mod markerset;
pub mod mesh;
pub mod mocap;

pub use error::{Error, Result};
