//! `markerskin view`: plays a take on a mesh in a window at the take's rate, through the GPU
//! engine (`run_frame`, one frame per presented picture) and the stimulus renderer's shading
//! with the wrinkle map; the resolved picture is copied onto the window's surface.

mod guard;
mod input;

use super::chain_args::ChainArgs;
use super::view_scene::{framing, orbited, Scene};
use crate::bind::Method;
use crate::deform::engine::RunOptions;
use crate::deform::frames::HeadPose;
use crate::error::{Error, GpuFault};
use crate::experiment::chain::{prepare, Prepared};
use crate::gpu::GpuContext;
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::load_mesh;
use crate::render::camera::Framing;
use crate::render::gpu::StimulusRenderer;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::window::{Window, WindowId};

/// The keys, for `?` and `--help`.
pub const KEYS: &str = "space play/pause · ←/→ step a frame · PgUp/PgDn a second back/on · \
Home/End first/last frame · 0–9 that tenth of the take · right-drag scrub (across the window) · \
↑/↓ amplify ±0.1 · h head motion · w wrinkles · m next method (rebinds in the background) · \
left-drag orbit · r reset view · ? keys · q/Esc quit";

#[derive(clap::Args)]
#[command(after_help = format!("Keys: {KEYS}"))]
pub struct ViewArgs {
    /// Mesh (.glb .gltf .obj); default the embedded head with its correspondence.
    #[arg(long, requires = "correspondence")]
    mesh: Option<PathBuf>,
    /// The mesh's correspondence (with `--mesh`).
    #[arg(long, requires = "mesh")]
    correspondence: Option<PathBuf>,
    /// A labelled take; default the embedded CheeksMoCap. With `--live`, the reference
    /// (`--reference` names it too): its labels and rest pose.
    #[arg(long, visible_alias = "reference")]
    take: Option<PathBuf>,
    #[command(flatten)]
    chain: ChainArgs,
    #[arg(long, default_value_t = 1.0)]
    amplify: f32,
    #[arg(long)]
    no_head_motion: bool,
    #[arg(long)]
    no_wrinkles: bool,
    /// Frame width, pixels (1…8192).
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=8192))]
    width: u32,
    /// Frame height, pixels (1…8192).
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=8192))]
    height: u32,
    /// Save the picture presented as frame `--screenshot-after` here, then exit 0.
    #[arg(long, requires = "screenshot_after")]
    screenshot: Option<PathBuf>,
    /// Presented frames before the screenshot (1: the first; with `--live`, the first drawn
    /// from a live frame).
    #[arg(long, requires = "screenshot", value_parser = clap::value_parser!(u64).range(1..))]
    screenshot_after: Option<u64>,
    /// The take's frame to start at.
    #[arg(long, default_value_t = 0)]
    start: usize,
    /// Show every frame of the take in turn, one per presented picture, instead of keeping
    /// to the take's rate (for recordings and tests: the same frames on any machine).
    #[arg(long)]
    every_frame: bool,
    /// Live marker frames from udp://HOST:PORT (`markerskin stream` sends a take) instead of
    /// the take, which stays the reference: its labels, and its rest frame as the rest pose
    /// (the performer's own first complete frame with `--rest-from-live`).
    #[arg(long)]
    live: Option<String>,
    /// With `--live`: the performer's own first complete frame (the first whose rigid markers
    /// fit the reference's) is their rest pose, and their
    /// motion from it is carried onto the reference's rest (another performer, another
    /// capture volume), instead of measuring every frame against the reference's rest.
    #[arg(long, requires = "live")]
    rest_from_live: bool,
    /// Play the mesh's own blendshape rig: each frame's markers (the take's or `--live` ones)
    /// solved for its weights (as `solve-blendshapes`) and posed by the GPU engine.
    #[arg(long, conflicts_with_all = ["method", "binding"])]
    rig: bool,
}

struct Window3 {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: GpuContext,
    scene: Scene,
    framing: Framing,
    orbit: (f32, f32),
}

struct App {
    args: ViewArgs,
    set: MarkerSet,
    corr: (Correspondence, PathBuf),
    mesh_path: PathBuf,
    take: crate::mocap::Take,
    state: Option<Window3>,
    error: Option<anyhow::Error>,
    frame: f64,
    playing: bool,
    clock: Instant,
    amplify: f32,
    head_motion: bool,
    wrinkles: bool,
    presented: u64,
    /// Presented pictures that count toward `--screenshot-after`: with `--live`, only those
    /// drawn from a live frame (the take's rest pose shows until the first arrives).
    counted: u64,
    drag: Option<(f64, f64)>,
    /// The right button held: how far across the window the cursor is picks the frame.
    scrubbing: bool,
    cursor: (f64, f64),
    rebind: Option<std::sync::mpsc::Receiver<Result<Prepared>>>,
    frame_ms: f64,
    /// The latest frames' times from the redraw's start (the marker frame taken) to the
    /// picture presented, in ms, for the median and p99 printed with a screenshot.
    frame_times: Vec<f64>,
    live: Option<super::view_live::Live>,
}

pub fn run_view(args: ViewArgs) -> Result<()> {
    super::outputs_ready(&[("--screenshot", args.screenshot.as_deref(), "png")])?;
    let (mesh_path, corr_path) = match (&args.mesh, &args.correspondence) {
        (Some(m), Some(c)) => (m.clone(), c.clone()),
        _ => (
            crate::defaults::asset("assets/LeePerrySmith.glb"),
            crate::defaults::asset("assets/correspondences/LeePerrySmith.toml"),
        ),
    };
    let take_path = args
        .take
        .clone()
        .unwrap_or_else(|| crate::defaults::asset("assets/takes/CheeksMoCap.trc"));
    let corr = Correspondence::load(&corr_path)?;
    let set = super::marker_set_for(None, &corr)?;
    let take = super::read_take(&take_path, false)?;
    if args.start >= take.frames() {
        bail!(
            "--start {}: {} has {} frames (0 to {})",
            args.start,
            take_path.display(),
            take.frames(),
            take.frames().saturating_sub(1)
        );
    }
    let event_loop = EventLoop::new()
        .map_err(|e| Error::gpu(GpuFault::NoDevice, format!("view: no window system ({e})")))?;
    let mut app = App {
        amplify: args.amplify,
        head_motion: !args.no_head_motion,
        wrinkles: !args.no_wrinkles,
        frame: args.start as f64,
        args,
        set,
        corr: (corr, corr_path),
        mesh_path,
        take,
        state: None,
        error: None,
        playing: true,
        clock: Instant::now(),
        presented: 0,
        counted: 0,
        drag: None,
        scrubbing: false,
        cursor: (0.0, 0.0),
        rebind: None,
        frame_ms: 0.0,
        frame_times: Vec::new(),
        live: None,
    };
    guard::run_until_the_window_system_fails(event_loop, &mut app)?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// The chain for `method` (the saved stages of `--retarget` / `--binding` on the first).
fn prepared(
    mesh_path: &std::path::Path,
    corr: &(Correspondence, PathBuf),
    take: &crate::mocap::Take,
    set: &MarkerSet,
    chain: &ChainArgs,
    method: Option<Method>,
) -> Result<Prepared> {
    let mesh = load_mesh(mesh_path, corr.0.mesh_node.as_deref())?;
    let mut opts = chain.options()?;
    if let Some(m) = method {
        opts.saved_binding = None;
        opts.bind.method = m;
    }
    Ok(prepare(mesh, take, &corr.0, &corr.1, set, &opts)?)
}

impl App {
    fn open(&mut self, event_loop: &ActiveEventLoop) -> Result<Window3> {
        let attrs = Window::default_attributes()
            .with_title("markerskin view")
            .with_inner_size(winit::dpi::PhysicalSize::new(
                self.args.width,
                self.args.height,
            ));
        let window = Arc::new(
            event_loop
                .create_window(attrs)
                .map_err(|e| Error::gpu(GpuFault::NoDevice, format!("view: no window ({e})")))?,
        );
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let surface = instance.create_surface(window.clone()).map_err(|e| {
            Error::gpu(
                GpuFault::NoDevice,
                format!("view: no surface for the window ({e})"),
            )
        })?;
        // WGPU_ADAPTER_NAME picks it, as for every other command.
        let adapter = pollster::block_on(crate::gpu::adapter_for(&instance, Some(&surface)))?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| Error::gpu(GpuFault::NoDevice, format!("view: {e}")))?;
        let ctx = GpuContext::from_device(&adapter, device, queue);
        let caps = surface.get_capabilities(&adapter);
        use wgpu::TextureFormat as F;
        let format = [
            F::Bgra8UnormSrgb,
            F::Rgba8UnormSrgb,
            F::Bgra8Unorm,
            F::Rgba8Unorm,
        ]
        .into_iter()
        .find(|f| caps.formats.contains(f))
        .with_context(|| format!("view: no 8-bit surface format among {:?}", caps.formats))?;
        if !caps.usages.contains(wgpu::TextureUsages::COPY_DST) {
            anyhow::bail!("view: the window's surface cannot be copied to");
        }
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_DST,
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes[0],
            view_formats: vec![],
            color_space: wgpu::SurfaceColorSpace::Auto,
        };
        surface.configure(&ctx.device, &config);
        let p = prepared(
            &self.mesh_path,
            &self.corr,
            &self.take,
            &self.set,
            &self.args.chain,
            None,
        )?;
        for note in p.binding.report.left_out.iter().chain(&p.notes) {
            eprintln!("warning: {note}");
        }
        if let Some(url) = &self.args.live {
            let rest_from_live = self.args.rest_from_live;
            self.live = Some(super::view_live::Live::new(
                url,
                &p,
                &self.set,
                rest_from_live,
            )?);
        }
        let size = (config.width, config.height);
        let scene = Scene::new(&ctx, p, &self.set, size, format, self.args.rig)?;
        let framing = framing(&scene.p, config.width, config.height);
        eprintln!(
            "'{}' ({} vertices) on {}; keys: {KEYS}",
            scene.p.mesh.name,
            scene.p.mesh.vertex_count(),
            ctx.report.name
        );
        Ok(Window3 {
            window,
            surface,
            config,
            ctx,
            scene,
            framing,
            orbit: (0.0, 0.0),
        })
    }

    /// Deforms the current frame, draws it and presents it; saves the screenshot when due.
    fn redraw(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let start = Instant::now();
        let Some(w) = self.state.as_mut() else {
            return Ok(());
        };
        let rate = self.take.rate_hz.max(1e-3);
        let dt = self.clock.elapsed().as_secs_f64();
        self.clock = Instant::now();
        let s = &mut w.scene;
        let n = s.batch.frames().max(1);
        if self.playing && self.presented > 0 {
            let step = if self.args.every_frame {
                1.0
            } else {
                dt * rate
            };
            self.frame += step;
        }
        // Playing, stepping and paging on wrap at the end of the take, as playback loops
        // (stepping and paging back stop at its start).
        self.frame = self.frame.rem_euclid(n as f64);
        let f = (self.frame as usize).min(n - 1);
        let m = s.batch.markers;
        let opts = RunOptions {
            amplify: self.amplify,
            head_motion: self.head_motion,
            normals: true,
        };
        // Whether this picture shows a new marker frame: only those are timed (a live view
        // redraws the last frame until the next arrives).
        let mut fresh = true;
        let (deltas, head) = match &mut self.live {
            Some(live) => {
                fresh = live.poll(s)?;
                if live.deltas.len() != m {
                    live.deltas = vec![[0.0; 3]; m];
                }
                (&live.deltas[..], live.head)
            }
            None => (&s.batch.deltas[f * m..(f + 1) * m], s.batch.head[f]),
        };
        let head = if self.head_motion {
            head
        } else {
            HeadPose::IDENTITY
        };
        s.engine.run_frame(&w.ctx, deltas, head, opts)?;
        let map = match (&s.wrinkles, self.wrinkles) {
            (Some((meter, blender)), true) => {
                let from_take;
                let markers: &[glam::DVec3] = match &self.live {
                    Some(live) => &live.markers,
                    None => {
                        from_take = super::view_scene::take_frame(&s.p, f);
                        &from_take
                    }
                };
                let mut rates = Vec::new();
                meter.rates(markers, f64::from(self.amplify), &mut rates);
                blender.blend(&w.ctx, &crate::wrinkle::compression::blend_weights(&rates))?;
                Some(&blender.output)
            }
            _ => None,
        };
        let framing = orbited(&w.framing, w.orbit);
        s.renderer.draw(&w.ctx, &s.engine, 0, &framing, map)?;
        let frame = match w.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            other => {
                w.surface.configure(&w.ctx.device, &w.config);
                eprintln!("warning: surface: {other:?}");
                return Ok(());
            }
        };
        let mut encoder = w.ctx.device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_texture(
            s.renderer.resolved.as_image_copy(),
            frame.texture.as_image_copy(),
            wgpu::Extent3d {
                width: w.config.width,
                height: w.config.height,
                depth_or_array_layers: 1,
            },
        );
        w.ctx.queue.submit([encoder.finish()]);
        w.window.pre_present_notify();
        w.ctx.queue.present(frame);
        self.presented += 1;
        if self.live.as_ref().is_none_or(|l| l.frames > 0) {
            self.counted += 1;
        }
        let ms = start.elapsed().as_secs_f64() * 1e3;
        if self.frame_times.len() >= 10_000 {
            self.frame_times.drain(..5_000);
        }
        if fresh {
            self.frame_times.push(ms);
        }
        self.frame_ms = if self.presented == 1 {
            ms
        } else {
            0.9 * self.frame_ms + 0.1 * ms
        };
        let source = match &self.live {
            Some(l) => {
                let st = l.stats();
                format!(
                    "live {} (late {}, of them reordered {}, dropped {}, malformed {}, restarts {}, \
                     unknown labels {}, implausible {})",
                    l.frames,
                    st.late,
                    st.reordered,
                    st.dropped,
                    st.malformed,
                    st.restarts,
                    st.unknown,
                    st.implausible
                )
            }
            None => format!("frame {f}/{n}"),
        };
        w.window.set_title(&format!(
            "markerskin view · {source} · amplify {:.1} · {} · head {} · wrinkles {} · {:.1} ms",
            self.amplify,
            s.method.name(),
            if self.head_motion { "on" } else { "off" },
            if self.wrinkles && s.wrinkles.is_some() {
                "on"
            } else {
                "off"
            },
            self.frame_ms
        ));
        if let (Some(path), Some(after)) = (&self.args.screenshot, self.args.screenshot_after) {
            if self.counted >= after.max(1) {
                let shot = image::DynamicImage::ImageRgba8(s.renderer.read(&w.ctx)?);
                crate::io::write_png(path, &shot)?;
                let (median, p99) = super::latency::median_p99(&self.frame_times);
                println!(
                    "saved presented frame {} ({}) to {}; {:.1} ms per frame (marker frame to \
                     presented: median {median:.1} ms, p99 {p99:.1} ms over {} frames)",
                    self.counted,
                    if self.live.is_some() {
                        source
                    } else {
                        format!("take frame {f}")
                    },
                    path.display(),
                    self.frame_ms,
                    self.frame_times.len()
                );
                event_loop.exit();
            }
        }
        Ok(())
    }

    /// Binds the next method on a thread; the scene switches when it is done.
    fn rebind_next(&mut self) {
        let (Some(w), None) = (&self.state, &self.rebind) else {
            return;
        };
        if self.args.rig {
            eprintln!("--rig plays the mesh's own targets: there is no binding to change");
            return;
        }
        let all = Method::ALL;
        let i = all.iter().position(|m| *m == w.scene.method).unwrap_or(0);
        let next = all[(i + 1) % all.len()];
        eprintln!("binding with {} …", next.name());
        let (mesh, corr, take, set, chain) = (
            self.mesh_path.clone(),
            self.corr.clone(),
            self.take.clone(),
            self.set.clone(),
            self.args.chain.clone(),
        );
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(prepared(&mesh, &corr, &take, &set, &chain, Some(next)));
        });
        self.rebind = Some(rx);
    }

    fn poll_rebind(&mut self) -> Result<()> {
        let Some(rx) = &self.rebind else {
            return Ok(());
        };
        let Ok(p) = rx.try_recv() else { return Ok(()) };
        self.rebind = None;
        let p = p?;
        if let Some(w) = self.state.as_mut() {
            w.scene = Scene::new(
                &w.ctx,
                p,
                &self.set,
                (w.config.width, w.config.height),
                w.config.format,
                false,
            )?;
            eprintln!("now {}", w.scene.method.name());
        }
        Ok(())
    }

    fn resize(&mut self, width: u32, height: u32) -> Result<()> {
        let Some(w) = self.state.as_mut() else {
            return Ok(());
        };
        if width == 0 || height == 0 || (width, height) == (w.config.width, w.config.height) {
            return Ok(());
        }
        w.config.width = width;
        w.config.height = height;
        w.surface.configure(&w.ctx.device, &w.config);
        let s = &mut w.scene;
        s.renderer = StimulusRenderer::with_format(
            &w.ctx,
            &s.engine,
            &s.p.mesh,
            width,
            height,
            w.config.format,
        )?;
        w.framing = framing(&s.p, width, height);
        Ok(())
    }

    fn fail(&mut self, e: anyhow::Error, event_loop: &ActiveEventLoop) {
        self.error.get_or_insert(e);
        event_loop.exit();
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.state.is_some() {
            return;
        }
        match self.open(event_loop) {
            Ok(w) => {
                self.clock = Instant::now();
                self.state = Some(w);
            }
            Err(e) => self.fail(e, event_loop),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let result = match event {
            WindowEvent::CloseRequested => {
                event_loop.exit();
                Ok(())
            }
            WindowEvent::Resized(size) => self.resize(size.width, size.height),
            WindowEvent::RedrawRequested => {
                self.poll_rebind().and_then(|_| self.redraw(event_loop))
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                self.key(&event.logical_key, event_loop);
                Ok(())
            }
            WindowEvent::MouseInput { state, button, .. } => {
                self.button(button, state);
                Ok(())
            }
            WindowEvent::CursorMoved { position, .. } => {
                self.moved_to(position.x, position.y);
                Ok(())
            }
            _ => Ok(()),
        };
        if let Err(e) = result {
            self.fail(e, event_loop);
        }
    }

    fn about_to_wait(&mut self, _: &ActiveEventLoop) {
        if let Some(w) = &self.state {
            w.window.request_redraw();
        }
    }
}
