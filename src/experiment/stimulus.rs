//! One stimulus rendered into a folder: PNG frames, a contact sheet, an MP4 when ffmpeg is on
//! PATH, and `stimulus.json` (its manifest row), written last. On the GPU the engine deforms
//! batches of frames, the wrinkle blend makes each frame's map and the renderer draws the
//! engine's buffers in place; without an adapter the CPU path draws the same frames.

use super::chain::Prepared;
use super::progress::Progress;
use super::spec::{RenderSettings, Stimulus};
use crate::deform::engine::{DeformEngine, RunOptions};
use crate::deform::frames::FrameBatch;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::markerset::MarkerSet;
use crate::picture::{contact_sheet, Canvas};
use crate::render::{Framing, StimulusRenderer};
use crate::wrinkle::{
    compression_track, CompressionOptions, CompressionTrack, NormalMap, RegionMaps,
};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

/// What a finished stimulus is: one row of the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StimulusRecord {
    /// The stimulus id, also its folder name.
    pub id: String,
    /// Name of the mesh entry.
    pub mesh: String,
    /// Name of the take entry.
    pub take: String,
    /// Name of the binding method.
    pub method: String,
    /// Factor on the marker displacements (1 = as captured).
    pub amplify: f64,
    /// Whether wrinkle maps were drawn (false when asked for on a mesh without UVs).
    pub wrinkles: bool,
    /// Whether the take's rigid head motion moved the head.
    pub head_motion: bool,
    /// Geometric modification preset ("none" for the mesh as it is).
    pub morph: String,
    /// Number of frames rendered.
    pub frames: usize,
    /// Stimulus frame rate, frames per second.
    pub fps: f64,
    /// Length of the stimulus, seconds (`frames / fps`).
    pub duration_s: f64,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// `gpu (<adapter>)` or `cpu`.
    pub engine: String,
    /// Frame files, relative to the stimulus folder: frames/frame_00000.png, ...
    pub frames_dir: String,
    /// The contact sheet's file, relative to the stimulus folder (contact_sheet.png).
    pub contact_sheet: String,
    /// stimulus.mp4, or empty when none was made (`video_note` says why).
    pub video: String,
    /// How the video came about: "ffmpeg", or why there is none.
    pub video_note: String,
    /// SHA-256 over the frame PNGs in order, then the contact sheet.
    pub sha256: String,
    /// Wall-clock seconds the rendering took.
    pub render_seconds: f64,
    /// SHA-256 of what decided these pictures (`batch::settings_digest`): a later run asking
    /// for anything else renders the stimulus again instead of keeping it. Empty in records
    /// written before it was kept, which are rendered again too.
    #[serde(default)]
    pub settings: String,
}

/// Everything one stimulus needs besides its conditions.
pub struct Job<'a> {
    /// The stimulus' mesh prepared for its take.
    pub prepared: &'a Prepared,
    /// The marker set the mesh's correspondence names.
    pub set: &'a MarkerSet,
    /// The stimulus: its id and conditions.
    pub stimulus: &'a Stimulus,
    /// Name of the mesh entry, for the record.
    pub mesh_name: &'a str,
    /// Name of the take entry, for the record.
    pub take_name: &'a str,
    /// [start, end) of the take to render, seconds; the whole take when None.
    pub seconds: Option<[f64; 2]>,
    /// Size, frame rate, wrinkle resolution and video switch.
    pub settings: &'a RenderSettings,
    /// The default region maps of this mesh and take (when wrinkles are on and it has UVs).
    pub regions: Option<&'a RegionMaps>,
    /// What decided the stimulus' pictures, for its record (`StimulusRecord::settings`).
    pub digest: &'a str,
}

/// Take frames of the stimulus: its span stepped to the stimulus frame rate.
pub fn key_frames(rate_hz: f64, frames: usize, seconds: Option<[f64; 2]>, fps: f64) -> Vec<usize> {
    let (a, b) = match seconds {
        Some([a, b]) => (
            ((a * rate_hz).floor() as usize).min(frames),
            ((b * rate_hz).ceil() as usize).min(frames),
        ),
        None => (0, frames),
    };
    // Stimulus frame k shows the take at k / fps past the span's first frame, the nearest take
    // frame: a rate the take's is no multiple of keeps its timing (stepping a 100 Hz take by 3
    // for 30 fps played it 11 % slow, 120 fps of a 60 Hz take at twice its speed), and a rate
    // above the take's shows frames twice.
    let n = ((b.saturating_sub(a)) as f64 * fps / rate_hz - 1e-9)
        .ceil()
        .max(0.0) as usize;
    (0..n)
        .map(|k| (a + (k as f64 * rate_hz / fps).round() as usize).min(b.saturating_sub(1)))
        .collect()
}

/// Frames rendered so far, hashed and kept for the contact sheet.
struct Output<'a> {
    dir: &'a Path,
    hash: Sha256,
    sheet_at: Vec<usize>,
    tiles: Vec<Canvas>,
    written: usize,
}

impl Output<'_> {
    fn frame(&mut self, image: image::RgbImage) -> Result<()> {
        #[cfg(feature = "test-support")]
        test_frame_delay();
        let path = self
            .dir
            .join("frames")
            .join(format!("frame_{:05}.png", self.written));
        let mut bytes = Vec::new();
        image
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .map_err(|e| Error::format(&path, "png", e.to_string()))?;
        crate::io::write_atomic(&path, &bytes)?;
        self.hash.update(&bytes);
        if self.sheet_at.contains(&self.written) {
            let w = 320;
            let h = (image.height() as u64 * w as u64 / image.width().max(1) as u64).max(1) as u32;
            let small =
                image::imageops::resize(&image, w, h, image::imageops::FilterType::Triangle);
            self.tiles.push(Canvas { image: small });
        }
        self.written += 1;
        Ok(())
    }
}

/// The contact sheet's tile captions: the take frame and time of each picked key.
fn tile_labels(keys: &[usize], sheet_at: &[usize], rate_hz: f64) -> Vec<String> {
    sheet_at
        .iter()
        .map(|&k| {
            let t = keys[k] as f64 / rate_hz;
            format!("take frame {} ({t:.2} s)", keys[k])
        })
        .collect()
}

/// Test scaffolding (`test-support` only): `MARKERSKIN_TEST_FRAME_DELAY_MS` milliseconds of
/// sleep per frame written, so the cluster test (`scripts/slurm/test-cluster.sh`) can requeue a
/// task while it renders: its tasks had come to finish between two polls of the queue.
#[cfg(feature = "test-support")]
fn test_frame_delay() {
    static DELAY: std::sync::OnceLock<Option<u64>> = std::sync::OnceLock::new();
    let delay = DELAY.get_or_init(|| {
        std::env::var("MARKERSKIN_TEST_FRAME_DELAY_MS")
            .ok()
            .and_then(|v| v.parse().ok())
    });
    if let Some(ms) = *delay {
        std::thread::sleep(std::time::Duration::from_millis(ms));
    }
}

/// Renders `job` into `dir` (which the caller renames into place when this returns Ok).
pub fn render_stimulus(
    job: &Job,
    ctx: Option<&GpuContext>,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<StimulusRecord> {
    let started = std::time::Instant::now();
    let p = job.prepared;
    let s = job.stimulus;
    let keys = key_frames(
        p.take.rate_hz,
        p.take.frames(),
        job.seconds,
        job.settings.fps,
    );
    if keys.is_empty() {
        return Err(Error::invalid_field(
            "stimulus",
            format!("stimuli[{}]", s.id),
            format!("{}: the take's span holds no frames", s.id),
        ));
    }
    // A span past the take's end would be rendered shorter than asked: refused, not cut.
    let length = p.take.frames() as f64 / p.take.rate_hz;
    if let Some([_, end]) = job.seconds {
        if end > length + 0.5 / p.take.rate_hz {
            return Err(Error::invalid_field(
                "stimulus",
                "takes.seconds",
                format!(
                    "{}: the span ends at {end} s, the take {} at {length:.3} s",
                    s.id, job.take_name
                ),
            ));
        }
    }
    let batch = p.frame_batch(&keys)?;
    let wrinkles = match (s.wrinkles, job.regions) {
        (true, Some(regions)) => {
            let opts = CompressionOptions {
                reference_frame: p.retarget.rest_frame(),
                amplify: s.amplify,
                ..CompressionOptions::default()
            };
            Some((compression_track(&p.take, job.set, &opts)?, regions))
        }
        _ => None,
    };
    let n = keys.len();
    let mut out = Output {
        dir,
        hash: Sha256::new(),
        sheet_at: crate::picture::sheet_indices(n, 8),
        tiles: Vec::new(),
        written: 0,
    };
    progress.frames(n);
    let (w, h) = (job.settings.width, job.settings.height);
    let work = Work {
        job,
        batch: &batch,
        keys: &keys,
        wrinkles: wrinkles.as_ref(),
    };
    let engine = match ctx {
        Some(ctx) => {
            gpu_frames(ctx, &work, &mut out, progress)?;
            format!("gpu ({})", ctx.report.name)
        }
        None => {
            cpu_frames(&work, &mut out, progress)?;
            "cpu".to_string()
        }
    };
    let mut tiles = std::mem::take(&mut out.tiles);
    for (tile, label) in tiles
        .iter_mut()
        .zip(tile_labels(&keys, &out.sheet_at, p.take.rate_hz))
    {
        tile.text(6, 6, &label, 1, [0, 0, 0], [255, 255, 255]);
    }
    let sheet_path = dir.join("contact_sheet.png");
    contact_sheet(&tiles, 4).save_png(&sheet_path)?;
    out.hash.update(crate::io::read(&sheet_path)?);
    let (video, video_note) = if job.settings.video {
        encode_video(dir, job.settings.fps)
    } else {
        (String::new(), "video switched off".into())
    };
    Ok(StimulusRecord {
        id: s.id.clone(),
        mesh: job.mesh_name.into(),
        take: job.take_name.into(),
        method: s.method.name().into(),
        amplify: s.amplify,
        wrinkles: wrinkles.is_some(),
        head_motion: s.head_motion,
        morph: s.morph.clone(),
        frames: n,
        fps: job.settings.fps,
        duration_s: n as f64 / job.settings.fps,
        width: w,
        height: h,
        engine,
        frames_dir: "frames".into(),
        contact_sheet: "contact_sheet.png".into(),
        video,
        video_note,
        sha256: format!("{:x}", out.hash.finalize()),
        render_seconds: started.elapsed().as_secs_f64(),
        settings: job.digest.into(),
    })
}

type Wrinkles<'a> = (CompressionTrack, &'a RegionMaps);

/// What both frame paths draw: the stimulus, its frames' marker input, their take frames and
/// wrinkle weights.
struct Work<'a> {
    job: &'a Job<'a>,
    batch: &'a FrameBatch,
    keys: &'a [usize],
    wrinkles: Option<&'a Wrinkles<'a>>,
}

fn gpu_frames(ctx: &GpuContext, w: &Work, out: &mut Output, progress: &dyn Progress) -> Result<()> {
    let Work {
        job,
        batch,
        keys,
        wrinkles,
    } = *w;
    let p = job.prepared;
    let setup = p.mesh_setup();
    let mut engine = DeformEngine::new(ctx, &setup)?;
    let (w, h) = (job.settings.width, job.settings.height);
    let renderer = StimulusRenderer::new(ctx, &engine, &p.mesh, w, h)?;
    let blender = match wrinkles {
        Some((_, regions)) => {
            let base = NormalMap::flat(regions.resolution, regions.resolution);
            Some(crate::wrinkle::gpu::WrinkleBlender::new(
                ctx,
                &base,
                &regions.maps,
            )?)
        }
        None => None,
    };
    let rest: Vec<glam::DVec3> = p
        .retarget
        .markers
        .iter()
        .map(|m| glam::DVec3::from(m.position))
        .collect();
    let framing = Framing::face(&p.retarget.mesh_frame, &rest, w as f32 / h as f32, 1.25);
    let opts = RunOptions {
        amplify: job.stimulus.amplify as f32,
        head_motion: job.stimulus.head_motion,
        normals: true,
    };
    let mut first = 0;
    while first < batch.frames() {
        let part = batch.slice(first..(first + engine.capacity()).min(batch.frames()));
        engine.run(ctx, &part, opts)?;
        for i in 0..part.frames() {
            #[cfg(feature = "test-support")]
            crate::gpu::fault::at_frame(ctx, &job.stimulus.id, first + i)?;
            let map = match (&blender, wrinkles) {
                (Some(b), Some((track, _))) => {
                    b.blend(ctx, &track.weights(keys[first + i]))?;
                    Some(&b.output)
                }
                _ => None,
            };
            renderer.draw(ctx, &engine, i, &framing, map)?;
            let picture = image::DynamicImage::ImageRgba8(renderer.read(ctx)?).to_rgb8();
            out.frame(picture)?;
            progress.frame_done();
        }
        first += part.frames();
    }
    Ok(())
}

fn cpu_frames(w: &Work, out: &mut Output, progress: &dyn Progress) -> Result<()> {
    let Work {
        job,
        batch,
        keys,
        wrinkles,
    } = *w;
    let p = job.prepared;
    let v = p.mesh.vertex_count();
    let markers = p
        .retarget
        .markers
        .iter()
        .map(|m| glam::DVec3::from(m.position).as_vec3());
    let face = crate::picture::crop_around(&p.mesh, markers, 0.5);
    let view = crate::picture::View::facing(&p.retarget.mesh_frame);
    let base = wrinkles.map(|(_, r)| NormalMap::flat(r.resolution, r.resolution));
    // Chunks of frames, so memory stays at a chunk's positions whatever the take's length.
    const CHUNK: usize = 16;
    let mut positions = vec![[0.0f32; 3]; v * CHUNK];
    // Prepared once; each chunk's normals and tangents in one batched pass.
    let mut shading = crate::deform::normals::Normals::new(&p.mesh, &p.topo);
    let (mut normals, mut tangents) = (vec![[0.0f32; 3]; v * CHUNK], vec![[0.0f32; 4]; v * CHUNK]);
    let mut first = 0;
    while first < batch.frames() {
        let part = batch.slice(first..(first + CHUNK).min(batch.frames()));
        let at = &mut positions[..v * part.frames()];
        crate::deform::cpu::positions(
            &p.mesh.positions,
            &p.binding.influences,
            &p.rig,
            &part,
            RunOptions::positions(job.stimulus.amplify as f32, job.stimulus.head_motion),
            at,
        );
        let len = at.len();
        shading.frames(at, &mut normals[..len], &mut tangents[..len]);
        for i in 0..part.frames() {
            let map = match (wrinkles, &base) {
                (Some((track, regions)), Some(base)) => Some(crate::wrinkle::blend::blend(
                    base,
                    &regions.maps,
                    &track.weights(keys[first + i]),
                )?),
                _ => None,
            };
            let one = i * v..(i + 1) * v;
            let picture = crate::wrinkle::picture::render_deformed(
                &face,
                &at[one.clone()],
                &normals[one.clone()],
                &tangents[one],
                map.as_ref(),
                view,
                job.settings.width,
                job.settings.height,
            );
            out.frame(picture.image)?;
            progress.frame_done();
        }
        first += part.frames();
    }
    Ok(())
}

/// An MP4 of the frames with ffmpeg when it is on PATH: (file, note).
fn encode_video(dir: &Path, fps: f64) -> (String, String) {
    let status = std::process::Command::new("ffmpeg")
        .current_dir(dir)
        .args(["-y", "-loglevel", "error", "-framerate"])
        .arg(format!("{fps}"))
        .args([
            "-i",
            "frames/frame_%05d.png",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
        ])
        .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "stimulus.mp4"])
        .stdin(std::process::Stdio::null())
        .output();
    match status {
        Ok(o) if o.status.success() => ("stimulus.mp4".into(), "ffmpeg".into()),
        Ok(o) => (
            String::new(),
            format!(
                "ffmpeg failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ),
        ),
        Err(_) => (String::new(), "no ffmpeg on PATH: PNG frames only".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::{key_frames, tile_labels};
    use crate::picture::sheet_indices;

    /// Each stimulus frame shows the take at its own time: a rate the take's is a multiple of
    /// steps evenly, another keeps its timing by the nearest frame, a higher one repeats.
    #[test]
    fn key_frames_keep_the_stimulus_timing() {
        let at = |rate, fps| key_frames(rate, 10_000, Some([4.0, 4.5]), fps);
        assert_eq!(at(60.0, 30.0), (240..270).step_by(2).collect::<Vec<_>>());
        let hundred = at(100.0, 30.0);
        assert_eq!(hundred.len(), 15);
        for (k, &f) in hundred.iter().enumerate() {
            let shown = f as f64 / 100.0 - 4.0;
            assert!((shown - k as f64 / 30.0).abs() <= 0.5 / 100.0, "{k}: {f}");
        }
        let twice = at(60.0, 120.0);
        assert_eq!(twice.len(), 60);
        assert_eq!(&twice[..4], &[240, 241, 241, 242]);
        assert!(twice.iter().all(|&f| (240..270).contains(&f)));
    }

    /// A stimulus of 2-7 frames gets one tile per frame, each captioned with its own frame.
    #[test]
    fn short_stimuli_caption_every_tile_with_its_own_frame() {
        for n in 2..=7 {
            let keys: Vec<usize> = (0..n).map(|i| 100 + 3 * i).collect();
            let labels = tile_labels(&keys, &sheet_indices(n, 8), 60.0);
            let want: Vec<String> = keys
                .iter()
                .map(|&k| format!("take frame {k} ({:.2} s)", k as f64 / 60.0))
                .collect();
            assert_eq!(labels, want, "{n} frames");
        }
    }
}
