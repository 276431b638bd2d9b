//! Experiment batches (thesis §9–13 ran perception studies this way): meshes × takes ×
//! conditions expanded into stimuli, rendered into a tree named by condition with a manifest.
//! `chain` prepares a mesh for a take, the same for every command.

pub mod batch;
pub mod chain;
pub mod check;
pub mod progress;
pub mod spec;
pub mod stimulus;
mod validate;

pub use batch::{run_experiment, Summary};
pub use progress::{Lines, Progress};
pub use spec::{Experiment, Shard, Stimulus};
