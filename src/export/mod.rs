//! Outputs other tools read: binary glTF (GLB) of a mesh, vertex-coloured or animated with
//! morph targets, and NumPy arrays.

pub mod glb;
pub mod npy;
