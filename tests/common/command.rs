//! The built `markerskin` command, for the tests that run it.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The built command, to run in the crate's root.
pub fn markerskin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_markerskin"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// The built command under Xvfb (a 1280×720 screen of its own), in the crate's root.
#[allow(dead_code)] // The pipeline's binary opens no window.
pub fn markerskin_under_xvfb() -> Command {
    let mut c = Command::new("xvfb-run");
    c.args(["-a", "-s", "-screen 0 1280x720x24"])
        .arg(env!("CARGO_BIN_EXE_markerskin"))
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// What a finished run said: its exit code (-1 when a signal ended it), stdout and stderr.
#[allow(dead_code)] // The GPU binary reads its runs' outputs itself.
pub fn outcome(o: &Output) -> (i32, String, String) {
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A scratch folder for test files, `markerskin-<name>-<pid>` in the system's temp folder
/// (created if need be; one per process, so parallel runs never share one). Each test names
/// its own: `fresh_dir` empties it.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = scratch_path(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `scratch_dir`, emptied first, for a test that counts what it finds there (a folder left by
/// an earlier run under the same process id must not count).
pub fn fresh_dir(name: &str) -> PathBuf {
    std::fs::remove_dir_all(scratch_path(name)).ok();
    scratch_dir(name)
}

fn scratch_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("markerskin-{name}-{}", std::process::id()))
}
