//! The pipeline's integration tests, one binary (each test binary links the whole crate and
//! wgpu): readers and bad input, cleaning, retargeting, binding, fidelity, registration, the CLI.

#[path = "../common/command.rs"]
mod command;
#[path = "../common/shared.rs"]
mod shared;

mod bad_input;
mod bad_input_cli;
mod bind;
mod c3d_real;
mod clean_filter_rigid;
mod clean_gaps;
mod clean_ground_truth;
mod clean_integrity;
mod clean_label;
mod clean_merge;
mod clean_raw_takes;
mod cli;
mod cli_animate;
mod correspondences;
mod fidelity;
mod fuzz_corpus;
mod live;
mod mesh_real;
mod morph;
mod register;
mod retarget;
mod rig;
mod take_readers;
