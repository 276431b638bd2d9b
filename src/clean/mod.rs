//! Cleaning raw facial takes without user input (thesis §7.3): merge re-registered trajectories,
//! fill gaps, low-pass, split off the rigid head motion, label against a neutral reference.

pub mod corrupt;
pub mod evaluate;
pub mod filter;
mod gap_fit;
pub mod gaps;
mod head;
pub mod head_track_csv;
pub mod integrity;
pub mod label;
pub mod merge;
mod merge_events;
mod neighbours;
mod pattern;
mod pipeline;
mod register;
pub mod rigid;
pub mod rigidity;
pub mod spikes;

pub use pipeline::{clean_take, rigid_indices, CleanOptions, CleanReport, CleanResult};
