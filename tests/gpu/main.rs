//! The tests that open a GPU device, in one binary: GPU ≡ CPU deformation, stimulus
//! rendering, wrinkle blending and injected device faults. Without an adapter each says it was
//! skipped, and fails when MARKERSKIN_REQUIRE_GPU=1.

#[path = "../common/command.rs"]
mod command;
#[path = "../common/mod.rs"]
mod common;

mod faults;
mod gpu_deform;
mod render;
mod view;
mod wrinkle;

use markerskin::gpu::{gpu_required, GpuContext};

/// A device for test `what`, or None after saying the test was skipped; with
/// MARKERSKIN_REQUIRE_GPU=1 a missing adapter fails the test instead. The notice goes straight
/// to stderr, past the harness' capture, so a green run without a GPU says what it left out.
pub fn device(what: &str) -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(ctx) => Some(ctx),
        Err(e) if gpu_required() => panic!("MARKERSKIN_REQUIRE_GPU=1 but {e}"),
        Err(e) => {
            use std::io::Write;
            writeln!(std::io::stderr(), "SKIPPED {what}: {e}").ok();
            None
        }
    }
}
