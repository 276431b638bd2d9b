//! The WGSL sources, embedded so the binary needs no files beside it.

/// The deformation compute shaders (`deform.wgsl`): per-frame positions from the binding and
/// head pose, face and vertex normals, and the wrinkle pairs' compression.
pub const DEFORM: &str = include_str!("../shaders/deform.wgsl");
/// The wrinkle-map compute shader (`wrinkle.wgsl`): region normal maps blended over the base
/// map by their compression weights (thesis §8.6).
pub const WRINKLE: &str = include_str!("../shaders/wrinkle.wgsl");
/// The stimulus render shaders (`render.wgsl`): the deformed mesh with its wrinkle map as a
/// normal map, lit by a three-point rig.
pub const RENDER: &str = include_str!("../shaders/render.wgsl");

/// Every shader with its file name, for validation.
pub const ALL: &[(&str, &str)] = &[
    ("deform.wgsl", DEFORM),
    ("wrinkle.wgsl", WRINKLE),
    ("render.wgsl", RENDER),
];

#[cfg(test)]
mod tests {
    /// Parses and validates each shader with naga, so shader errors fail `cargo test` on
    /// machines without a GPU.
    #[test]
    fn shaders_validate_with_naga() {
        for (name, source) in super::ALL {
            let module = naga::front::wgsl::parse_str(source)
                .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::default(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
            assert!(!module.entry_points.is_empty(), "{name} has no entry point");
        }
    }
}
