//! Outputs other tools read: binary glTF (GLB) of a mesh, optionally vertex-coloured.

pub mod glb;
