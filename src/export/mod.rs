//! Outputs other tools read: binary glTF (GLB) of a mesh, vertex-coloured or animated with
//! morph targets, and NumPy arrays.

pub mod glb;
mod gltf_doc;
pub mod npy;
pub mod rig_animation;
pub mod skinned;
