//! Files from `../shared/data` (beside the checkout in CI), which the repository cannot ship
//! (the facecap head has no licence to). A clone without them skips the tests that need them
//! and says so on the terminal, past the test harness' capture; `MARKERSKIN_REQUIRE_SHARED=1`
//! (CI sets it) turns a skip into a failure, so a green run never hides a missing case.

use std::io::Write;
use std::path::{Path, PathBuf};

/// `p` in the repository (relative to its root).
pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// One of the embedded takes, by file name.
pub fn take_asset(name: &str) -> PathBuf {
    repo(&format!("assets/takes/{name}"))
}

/// One of the embedded takes, read (the library's own loader, as the commands use).
pub fn embedded_take(name: &str) -> markerskin::mocap::Take {
    markerskin::defaults::take(name).unwrap()
}

/// `../shared/data/<rel>` when it is there; `None` (said on stderr) or a panic under
/// `MARKERSKIN_REQUIRE_SHARED=1` when not.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let path = repo("../shared/data").join(rel);
    if path.exists() {
        return Some(path);
    }
    let required = std::env::var("MARKERSKIN_REQUIRE_SHARED").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "{} is not there, and MARKERSKIN_REQUIRE_SHARED=1",
        path.display()
    );
    // Straight to the terminal: `eprintln!` is captured by the harness and shown only on failure.
    let _ = writeln!(
        std::io::stderr(),
        "skipped: {} is not there (needs ../shared/data)",
        path.display()
    );
    None
}
