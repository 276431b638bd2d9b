//! GPU context: adapter selection (WGPU_ADAPTER_NAME honoured), the device with the adapter's
//! full limits, and the choice between the GPU and the CPU reference path.
//!
//! GPU passes live with their stage (`deform::engine`, `wrinkle::gpu`, `render::gpu`); this
//! module only owns the device.

#[cfg(feature = "test-support")]
pub mod fault;

use crate::error::{Error, GpuFault, Result};
use serde::Serialize;
use std::sync::{Arc, Mutex};

/// Set to `1` to make a missing adapter an error instead of a fallback (CI sets it).
pub const REQUIRE_GPU_ENV: &str = "MARKERSKIN_REQUIRE_GPU";

/// Whether [`REQUIRE_GPU_ENV`] is set to `1`.
pub fn gpu_required() -> bool {
    std::env::var(REQUIRE_GPU_ENV).is_ok_and(|v| v.trim() == "1")
}

/// What an adapter is and the limits our passes are sized by.
#[derive(Clone, Debug, Serialize)]
pub struct AdapterReport {
    /// The adapter's name, as `WGPU_ADAPTER_NAME` matches it.
    pub name: String,
    /// The wgpu backend (Vulkan, Metal, Dx12, Gl, ...).
    pub backend: String,
    /// Discrete, integrated, virtual, CPU or other.
    pub device_type: String,
    /// The driver's name; empty where the backend does not say.
    pub driver: String,
    /// The driver's version text; empty where the backend does not say.
    pub driver_info: String,
    /// Bytes one storage binding may hold: what frame batches and parts are sized by.
    pub max_storage_buffer_binding_size: u64,
    /// Bytes one buffer may hold.
    pub max_buffer_size: u64,
    /// Workgroups a dispatch may have per dimension (dispatches are laid out 2D to stay under).
    pub max_compute_workgroups_per_dimension: u32,
    /// Invocations one workgroup may have.
    pub max_compute_invocations_per_workgroup: u32,
    /// Storage buffers one shader stage may bind.
    pub max_storage_buffers_per_shader_stage: u32,
}

impl AdapterReport {
    fn new(info: &wgpu::AdapterInfo, limits: &wgpu::Limits) -> Self {
        AdapterReport {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
            max_buffer_size: limits.max_buffer_size,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
            max_storage_buffers_per_shader_stage: limits.max_storage_buffers_per_shader_stage,
        }
    }
}

#[derive(Default)]
struct Health {
    lost: Option<String>,
    uncaught: Option<String>,
}

/// A wgpu error on one line: its description's lines joined.
fn one_line(e: &wgpu::Error) -> String {
    let text = match e {
        wgpu::Error::OutOfMemory { .. } => return "out of memory".into(),
        wgpu::Error::Validation { description, .. } | wgpu::Error::Internal { description, .. } => {
            description
        }
    };
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines.join(": ")
}

/// A wgpu device and queue, made here or handed in by an embedding application.
pub struct GpuContext {
    /// The device, opened with the adapter's full limits.
    pub device: wgpu::Device,
    /// The device's queue.
    pub queue: wgpu::Queue,
    /// The adapter the device was opened on and its limits.
    pub report: AdapterReport,
    /// Why the device was lost, and the first error raised outside an error scope, once
    /// wgpu reports them (devices this module opened only).
    health: Arc<Mutex<Health>>,
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    // No validation layers or debug labels in release runs; they slow lavapipe considerably.
    if !cfg!(debug_assertions) {
        desc.flags = wgpu::InstanceFlags::empty().with_env();
    }
    wgpu::Instance::new(desc)
}

/// Every adapter wgpu can see, for `inspect --gpu`.
pub fn list_adapters() -> Vec<AdapterReport> {
    let instance = instance();
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    adapters
        .iter()
        .map(|a| AdapterReport::new(&a.get_info(), &a.limits()))
        .collect()
}

async fn pick_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    adapter_for(instance, None).await
}

/// The adapter `WGPU_ADAPTER_NAME` names (by part of its name), else the preferred one; with
/// `surface`, one that can present to it (a viewer's window).
pub async fn adapter_for(
    instance: &wgpu::Instance,
    surface: Option<&wgpu::Surface<'_>>,
) -> Result<wgpu::Adapter> {
    if let Ok(wanted) = std::env::var("WGPU_ADAPTER_NAME") {
        let wanted_lc = wanted.to_lowercase();
        let adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        return adapters
            .into_iter()
            .filter(|a| surface.is_none_or(|s| a.is_surface_supported(s)))
            .find(|a| a.get_info().name.to_lowercase().contains(&wanted_lc))
            .ok_or_else(|| {
                Error::gpu(
                    GpuFault::NoDevice,
                    format!(
                        "WGPU_ADAPTER_NAME='{wanted}' matches no adapter (available: {})",
                        names.join(", ")
                    ),
                )
            });
    }
    instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env()
                .unwrap_or(wgpu::PowerPreference::HighPerformance),
            force_fallback_adapter: false,
            compatible_surface: surface,
            apply_limit_buckets: false,
        })
        .await
        .map_err(|e| Error::gpu(GpuFault::NoDevice, format!("no GPU adapter: {e}")))
}

impl GpuContext {
    /// Opens the preferred adapter with all of its limits.
    pub fn new() -> Result<GpuContext> {
        pollster::block_on(async {
            let instance = instance();
            let adapter = pick_adapter(&instance).await?;
            let limits = adapter.limits();
            let (device, queue) = adapter
                .request_device(&wgpu::DeviceDescriptor {
                    label: Some("markerskin"),
                    required_limits: limits.clone(),
                    ..Default::default()
                })
                .await
                .map_err(|e| {
                    Error::gpu(
                        GpuFault::NoDevice,
                        format!("cannot open device on '{}': {e}", adapter.get_info().name),
                    )
                })?;
            // A lost device fails its later calls silently (wgpu hands back invalid objects,
            // whose use is an error no scope catches, and wgpu's default is to panic), so the
            // loss and any uncaught error are recorded here and `checked` returns them.
            let health: Arc<Mutex<Health>> = Arc::default();
            let sink = health.clone();
            device.set_device_lost_callback(move |reason, message| {
                if let Ok(mut h) = sink.lock() {
                    let detail = if message.is_empty() {
                        String::new()
                    } else {
                        format!(": {message}")
                    };
                    h.lost
                        .get_or_insert(format!("device lost ({reason:?}){detail}"));
                }
            });
            let sink = health.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut h) = sink.lock() {
                    h.uncaught.get_or_insert(one_line(&e));
                }
            }));
            Ok(GpuContext {
                report: AdapterReport::new(&adapter.get_info(), &limits),
                device,
                queue,
                health,
            })
        })
    }

    /// Wraps a device and queue an application already owns (engine embedding). The
    /// application keeps its own device-lost and error handlers, so `unusable` stays None.
    pub fn from_device(
        adapter: &wgpu::Adapter,
        device: wgpu::Device,
        queue: wgpu::Queue,
    ) -> GpuContext {
        GpuContext {
            report: AdapterReport::new(&adapter.get_info(), &device.limits()),
            device,
            queue,
            health: Arc::default(),
        }
    }

    /// Why the device can no longer be trusted: lost, or an error raised outside a scope.
    pub fn unusable(&self) -> Option<String> {
        self.fault().map(|(_, why)| why)
    }

    /// As `unusable`, with the kind of fault.
    fn fault(&self) -> Option<(GpuFault, String)> {
        let h = self.health.lock().ok()?;
        h.lost
            .clone()
            .map(|why| (GpuFault::DeviceLost, why))
            .or_else(|| h.uncaught.clone().map(|why| (GpuFault::Validation, why)))
    }

    /// An error when the device is lost or raised an error outside a scope: what it made may
    /// be invalid, so nothing more is done with it.
    pub fn alive(&self) -> Result<()> {
        match self.fault() {
            Some((fault, why)) => Err(Error::gpu(
                fault,
                format!("GPU device '{}' unusable: {why}", self.report.name),
            )),
            None => Ok(()),
        }
    }

    /// Runs `f` and turns wgpu validation and out-of-memory errors into `Error::Gpu`
    /// instead of wgpu's default panic.
    pub fn checked<T>(&self, what: &str, f: impl FnOnce() -> T) -> Result<T> {
        self.alive()?;
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let value = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        match (v, o) {
            (Some(e), _) => Err(Error::gpu(GpuFault::Validation, format!("{what}: {e}"))),
            (None, Some(e)) => Err(Error::gpu(GpuFault::OutOfMemory, format!("{what}: {e}"))),
            (None, None) => self.alive().map(|_| value),
        }
    }
}

/// Which path does the per-frame work.
pub enum Engine {
    /// The CPU reference path.
    Cpu,
    /// The WGSL compute passes on this device.
    Gpu(GpuContext),
}

/// Which path the user asked for (`--cpu`, `--gpu` or neither).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnginePreference {
    /// GPU when an adapter exists, else the CPU path with a warning (an error when
    /// MARKERSKIN_REQUIRE_GPU=1).
    Auto,
    /// The CPU reference path.
    Cpu,
    /// The GPU, or an error when no adapter opens.
    Gpu,
}

impl Engine {
    /// Opens the engine `preference` asks for, falling back to the CPU only under `Auto`.
    pub fn select(preference: EnginePreference) -> Result<Engine> {
        match preference {
            EnginePreference::Cpu => Ok(Engine::Cpu),
            EnginePreference::Gpu => GpuContext::new().map(Engine::Gpu),
            EnginePreference::Auto => match GpuContext::new() {
                Ok(ctx) => Ok(Engine::Gpu(ctx)),
                Err(Error::Gpu { fault, message }) if gpu_required() => Err(Error::gpu(
                    fault,
                    format!("{message} ({REQUIRE_GPU_ENV}=1, so no CPU fallback)"),
                )),
                Err(e) => {
                    eprintln!("warning: {e}; using the CPU path");
                    Ok(Engine::Cpu)
                }
            },
        }
    }
    /// `"cpu"` or `"gpu"`, as reports and timings name the path.
    pub fn name(&self) -> &'static str {
        match self {
            Engine::Cpu => "cpu",
            Engine::Gpu(_) => "gpu",
        }
    }
}

/// A 2D texture's bytes, copied out and waited for: rows of `padded_row` bytes (a multiple of
/// wgpu::COPY_BYTES_PER_ROW_ALIGNMENT), the caller trims them.
pub fn read_texture(ctx: &GpuContext, texture: &wgpu::Texture, padded_row: u32) -> Result<Vec<u8>> {
    let size = texture.size();
    let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("texture readback"),
        size: padded_row as u64 * size.height as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &staging,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded_row),
                rows_per_image: Some(size.height),
            },
        },
        wgpu::Extent3d {
            depth_or_array_layers: 1,
            ..size
        },
    );
    ctx.queue.submit([encoder.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    staging.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r.is_ok());
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::gpu(GpuFault::Readback, format!("waiting for the GPU: {e}")))?;
    if rx.recv() != Ok(true) {
        ctx.alive()?;
        return Err(Error::gpu(
            GpuFault::Readback,
            "mapping a texture readback failed",
        ));
    }
    let bytes = staging
        .get_mapped_range(..)
        .map_err(|e| {
            Error::gpu(
                GpuFault::Readback,
                format!("reading the mapped buffer: {e}"),
            )
        })?
        .to_vec();
    Ok(bytes)
}
