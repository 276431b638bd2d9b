//! Shared by the tests that render experiments through the CLI.

use std::path::{Path, PathBuf};

/// Writes `dir/spec.toml`: four stimuli (amplify 1.0 and 1.5 × wrinkles on and off) of
/// LeePerrySmith animated by EyebrowsMoCap over `seconds` ("START, END"), at `size`, no video.
pub fn four_stimulus_spec(dir: &Path, seconds: &str, size: (u32, u32)) -> PathBuf {
    let root = env!("CARGO_MANIFEST_DIR");
    let text = format!(
        r#"
name = "batch"
[[meshes]]
name = "lee"
mesh = "{root}/assets/LeePerrySmith.glb"
correspondence = "{root}/assets/correspondences/LeePerrySmith.toml"
[[takes]]
name = "brows"
take = "{root}/assets/takes/EyebrowsMoCap.trc"
seconds = [{seconds}]
[conditions]
amplify = [1.0, 1.5]
wrinkles = [true, false]
[render]
width = {}
height = {}
video = false
"#,
        size.0, size.1
    );
    let path = dir.join("spec.toml");
    std::fs::write(&path, text).unwrap();
    path
}
