//! Adapter choice and the CPU fallback. One test in its own binary, because it changes the
//! process environment (WGPU_ADAPTER_NAME, MARKERSKIN_REQUIRE_GPU).

use markerskin::gpu::{gpu_required, list_adapters, Engine, EnginePreference, REQUIRE_GPU_ENV};
use markerskin::GpuFault;

#[test]
fn adapter_name_is_honoured_and_a_missing_adapter_falls_back_or_fails() {
    let required = gpu_required();
    // An adapter name nothing matches stands in for a machine without a GPU.
    std::env::set_var("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere");
    std::env::remove_var(REQUIRE_GPU_ENV);
    assert!(
        matches!(Engine::select(EnginePreference::Auto), Ok(Engine::Cpu)),
        "no adapter: the CPU path"
    );
    let none = Engine::select(EnginePreference::Gpu)
        .err()
        .expect("asking for the GPU with none is an error");
    assert_eq!(none.gpu_fault(), Some(GpuFault::NoDevice), "{none}");
    std::env::set_var(REQUIRE_GPU_ENV, "1");
    let err = Engine::select(EnginePreference::Auto)
        .err()
        .expect("required GPU missing is an error");
    assert!(err.to_string().contains(REQUIRE_GPU_ENV), "{err}");
    assert_eq!(err.gpu_fault(), Some(GpuFault::NoDevice), "{err}");
    assert!(
        err.to_string().contains("no-such-adapter-anywhere"),
        "{err}"
    );
    assert!(
        matches!(Engine::select(EnginePreference::Cpu), Ok(Engine::Cpu)),
        "--cpu never needs a GPU"
    );

    std::env::remove_var("WGPU_ADAPTER_NAME");
    let adapters = list_adapters();
    if adapters.is_empty() {
        assert!(!required, "{REQUIRE_GPU_ENV}=1 but wgpu lists no adapter");
        // Said past the harness' capture, so a green run says what it left out.
        use std::io::Write;
        writeln!(
            std::io::stderr(),
            "SKIPPED choosing a real adapter by name: wgpu lists none"
        )
        .ok();
        return;
    }
    // Naming a real adapter (case-insensitively, by part of its name) selects it.
    let wanted = &adapters[adapters.len() - 1];
    let fragment = wanted
        .name
        .split_whitespace()
        .next()
        .unwrap_or(&wanted.name)
        .to_uppercase();
    std::env::set_var("WGPU_ADAPTER_NAME", &fragment);
    match Engine::select(EnginePreference::Gpu) {
        Ok(Engine::Gpu(ctx)) => {
            assert!(ctx.report.name.to_uppercase().contains(&fragment));
            assert!(ctx.report.max_storage_buffer_binding_size >= 128 << 20);
        }
        Ok(Engine::Cpu) => panic!("asked for the GPU, got the CPU"),
        Err(e) => panic!("WGPU_ADAPTER_NAME={fragment}: {e}"),
    }
}
