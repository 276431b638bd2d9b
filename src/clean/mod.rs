//! Cleaning raw facial takes without user input (thesis §7.3): merge re-registered trajectories,
//! fill gaps, low-pass, split off the rigid head motion, label against a neutral reference.

pub mod corrupt;
pub mod filter;
pub mod gaps;
pub mod label;
pub mod merge;
pub mod rigid;
