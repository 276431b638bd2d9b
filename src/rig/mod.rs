//! Rigged faces: a mesh's own blendshapes (morph targets) driven by markers. `basis` is what
//! each target does to the markers, `solve` turns a take into the rig's weight curves per frame
//! (`solve-blendshapes`), `qp` the bounded least squares both use, `drive` the rig as virtual
//! markers the deformation engine poses (`view --rig`); the rig-fitted binding
//! (`bind::rig_fit`) learns skinning weights from the same basis.

pub mod basis;
pub mod drive;
pub mod qp;
pub mod solve;

pub use basis::RigBasis;
pub use drive::RigDrive;
pub use solve::{solve_take, BlendshapeSolver, Curves, RestPose, SolveOptions};
