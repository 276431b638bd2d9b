//! The CPU reference of shaders/deform.wgsl, written for speed: vertices in chunks across
//! threads (rayon), and inside a chunk up to `LANES` frames at once, so each vertex's weights
//! are read once per batch and the frame loop runs in SIMD lanes (deltas and head poses are
//! transposed to frame-minor arrays for that). A chunk's frames are staged in cache-sized rows
//! and leave as whole streamed cache lines; on AVX-512 machines whole tiles of 16 vertices go
//! through `avx512::tile`. A batch of one or two frames (a live frame) skips the lanes.

use super::frames::{FrameBatch, HeadPose, HeadRig};
use super::{Influences, RunOptions};
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use rayon::prelude::*;

/// Frames processed together per vertex.
pub(super) const LANES: usize = 16;
/// Vertices per task.
const CHUNK: usize = 2048;

/// One block of up to LANES frames, transposed: `dx[m * LANES + f]`, rotation rows `r[i][f]`,
/// and `t` the translation with the pivot folded in (R(p − c) + c + t = Rp + (c − Rc + t)).
pub(super) struct Block {
    pub(super) frames: usize,
    pub(super) dx: Vec<f32>,
    pub(super) dy: Vec<f32>,
    pub(super) dz: Vec<f32>,
    pub(super) r: [[f32; LANES]; 9],
    pub(super) t: [[f32; LANES]; 3],
}

fn block(batch: &FrameBatch, first: usize, head_motion: bool, pivot: [f32; 3]) -> Block {
    let frames = (batch.frames() - first).min(LANES);
    let m = batch.markers;
    let mut b = Block {
        frames,
        dx: vec![0.0; m * LANES],
        dy: vec![0.0; m * LANES],
        dz: vec![0.0; m * LANES],
        r: [[0.0; LANES]; 9],
        t: [[0.0; LANES]; 3],
    };
    for f in 0..LANES {
        for i in 0..3 {
            b.r[i * 4][f] = 1.0;
        }
    }
    for f in 0..frames {
        for j in 0..m {
            let d = batch.deltas[(first + f) * m + j];
            b.dx[j * LANES + f] = d[0];
            b.dy[j * LANES + f] = d[1];
            b.dz[j * LANES + f] = d[2];
        }
        if head_motion {
            let (rotation, shift) = head_transform(batch.head[first + f], pivot);
            let rm = rotation.transpose(); // rows as columns
            for (i, row) in [rm.x_axis, rm.y_axis, rm.z_axis].iter().enumerate() {
                b.r[3 * i][f] = row.x;
                b.r[3 * i + 1][f] = row.y;
                b.r[3 * i + 2][f] = row.z;
            }
            for i in 0..3 {
                b.t[i][f] = shift[i];
            }
        }
    }
    b
}

/// A head pose as the rotation and the translation with the pivot folded in:
/// R(p − c) + c + t = Rp + (c − Rc + t).
fn head_transform(pose: HeadPose, pivot: [f32; 3]) -> (glam::Mat3, glam::Vec3) {
    let rotation = glam::Mat3::from_quat(glam::Quat::from_array(pose.rotation));
    let c = glam::Vec3::from(pivot);
    let shift = c - rotation * c + glam::Vec3::from_slice(&pose.translation[..3]);
    (rotation, shift)
}

/// Batches of fewer frames than this run a frame at a time (`frame_by_frame`): a lane block
/// computes all sixteen lanes whatever the batch holds, so a frame alone paid for sixteen
/// (`bench --latency` on AVX2: 4.0–4.8 ms for the positions of one frame at 143 k vertices,
/// 1.1–1.4 ms a frame at a time).
const LANE_FRAMES: usize = 3;

/// Each frame of a short batch on its own (`positions` for a live frame): vertex chunks across
/// threads, written in place, the formula one vertex at a time.
fn frame_by_frame(job: &Job, batch: &FrameBatch, pivot: [f32; 3], out: &mut [[f32; 3]]) {
    let (v_count, m, k) = (job.base.len(), batch.markers, job.k);
    if v_count == 0 {
        return;
    }
    for (f, frame) in out.chunks_mut(v_count).take(batch.frames()).enumerate() {
        let deltas = &batch.deltas[f * m..(f + 1) * m];
        let (rotation, shift) = head_transform(batch.head[f], pivot);
        frame
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, rows)| {
                for (i, row) in rows.iter_mut().enumerate() {
                    let v = c * CHUNK + i;
                    let mut d = glam::Vec3::ZERO;
                    for s in v * k..(v + 1) * k {
                        let marker = job.influences.markers[s] as usize;
                        d += job.influences.weights[s] * glam::Vec3::from(deltas[marker]);
                    }
                    let p = glam::Vec3::from(job.base[v]) + job.amplify * d;
                    *row = if job.head_motion {
                        p + job.heads[v] * (rotation * p + shift - p)
                    } else {
                        p
                    }
                    .to_array();
                }
            });
    }
}

/// Vertices whose frames are gathered in a stack tile before they are written: one frame's
/// row of a tile is 64 × 12 bytes, twelve cache lines written whole.
const TILE: usize = 64;

thread_local! {
    /// Each worker's staging rows: a chunk's vertices for every frame of a block (L2-sized).
    static STAGING: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Output rows written by disjoint vertex chunks of every frame at once.
#[derive(Clone, Copy)]
struct Out(*mut f32);
// SAFETY: each task writes only rows f * V + v of its own vertex chunk; no two tasks share one.
unsafe impl Send for Out {}
// SAFETY: as for Send: shared, the pointer is only offset and written through disjointly.
unsafe impl Sync for Out {}

impl Out {
    /// # Safety
    /// `i` lies inside the output.
    unsafe fn at(self, i: usize) -> *mut f32 {
        // SAFETY: the caller keeps `i` inside the output, one allocation.
        unsafe { self.0.add(i) }
    }
}

/// The deformed positions of every frame of `batch`: `out[f * V + v]` (shaders/deform.wgsl
/// `positions`).
/// `opts` as the GPU engine takes them; `normals` asks nothing here (see `normals`).
pub fn positions(
    base: &[[f32; 3]],
    influences: &Influences,
    rig: &HeadRig,
    batch: &FrameBatch,
    opts: RunOptions,
    out: &mut [[f32; 3]],
) {
    positions_with(Kernel::detect(), base, influences, rig, batch, opts, out)
}

/// `positions` through a chosen kernel (the tests hold each SIMD kernel to the portable one).
pub(super) fn positions_with(
    kernel: Kernel,
    base: &[[f32; 3]],
    influences: &Influences,
    rig: &HeadRig,
    batch: &FrameBatch,
    opts: RunOptions,
    out: &mut [[f32; 3]],
) {
    let RunOptions {
        amplify,
        head_motion,
        ..
    } = opts;
    let v_count = base.len();
    assert_eq!(
        out.len(),
        v_count * batch.frames(),
        "output holds frames × vertices"
    );
    let pivot = rig.pivot;
    let job = Job {
        base,
        influences,
        heads: &rig.weights,
        amplify,
        head_motion,
        k: influences.k,
    };
    if batch.frames() < LANE_FRAMES {
        frame_by_frame(&job, batch, pivot, out);
        return;
    }
    let sink = Out(out.as_mut_ptr().cast());
    let mut first = 0;
    while first < batch.frames() {
        let b = block(batch, first, head_motion, pivot);
        (0..v_count.div_ceil(CHUNK)).into_par_iter().for_each(|c| {
            let chunk = c * CHUNK..((c + 1) * CHUNK).min(v_count);
            STAGING.with_borrow_mut(|rows| {
                rows.resize(LANES * 3 * CHUNK, 0.0);
                let mut v0 = chunk.start;
                while v0 < chunk.end {
                    let tile = v0..(v0 + TILE).min(chunk.end);
                    job.tile(&b, tile.clone(), chunk.start, rows, kernel);
                    v0 = tile.end;
                }
                let len = 3 * chunk.len();
                for f in 0..b.frames {
                    debug_assert!(first + f < batch.frames() && chunk.end <= v_count);
                    // SAFETY: the chunk's rows are this task's alone (see `Out`), f < frames.
                    unsafe {
                        let dst = sink.at(3 * ((first + f) * v_count + chunk.start));
                        write_row(dst, &rows[f * 3 * CHUNK..][..len]);
                    }
                }
            });
            // Streaming stores are weakly ordered: fence them before the task reports done.
            #[cfg(target_arch = "x86_64")]
            // SAFETY: sfence has no preconditions (SSE is baseline on x86_64).
            unsafe {
                std::arch::x86_64::_mm_sfence()
            };
        });
        first += b.frames;
    }
}

/// Copies one frame's row of a chunk to the output. The bulk goes out as non-temporal stores:
/// the rows are written once and never read back here, and plain stores would first read
/// every destination line (the output is far larger than the caches), which halves the
/// bandwidth left for writing.
///
/// # Safety
/// `dst` is valid for `src.len()` floats and no other thread writes them.
#[inline(always)]
unsafe fn write_row(dst: *mut f32, src: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_loadu_ps, _mm_stream_ps};
        // Only whole cache lines are streamed: a line written partly by streaming and partly
        // by plain stores (the neighbouring tile's) would flush its write-combining buffer early.
        let n = src.len();
        let mut i = 0;
        // The caller made `dst` valid for n floats that no other thread writes.
        while i < n && !(dst.wrapping_add(i) as usize).is_multiple_of(64) {
            // SAFETY: i < n.
            unsafe { *dst.add(i) = src[i] };
            i += 1;
        }
        while i + 16 <= n {
            for j in (i..i + 16).step_by(4) {
                // SAFETY: j + 4 ≤ n for both `dst` and `src`; unaligned loads, and the
                // streamed store is 16-byte aligned (dst + i is 64-byte aligned, j − i a
                // multiple of 4).
                unsafe { _mm_stream_ps(dst.add(j), _mm_loadu_ps(src.as_ptr().add(j))) };
            }
            i += 16;
        }
        while i < n {
            // SAFETY: i < n.
            unsafe { *dst.add(i) = src[i] };
            i += 1;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    // SAFETY: the caller made `dst` valid for src.len() floats; a slice never overlaps them.
    unsafe {
        std::ptr::copy_nonoverlapping(src.as_ptr(), dst, src.len())
    };
}

pub(super) struct Job<'a> {
    pub(super) base: &'a [[f32; 3]],
    pub(super) influences: &'a Influences,
    pub(super) heads: &'a [f32],
    pub(super) amplify: f32,
    pub(super) head_motion: bool,
    pub(super) k: usize,
}

/// The widest loop the processor runs.
#[derive(Clone, Copy, PartialEq, Debug)]
pub(super) enum Kernel {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Kernel {
    /// The widest kernel the processor runs.
    pub(super) fn detect() -> Kernel {
        #[cfg(target_arch = "x86_64")]
        {
            if super::avx512::available() {
                return Kernel::Avx512;
            }
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                return Kernel::Avx2;
            }
        }
        Kernel::Portable
    }
}

impl Job<'_> {
    /// One tile of at most TILE vertices into the chunk's staging rows.
    fn tile(
        &self,
        b: &Block,
        vs: std::ops::Range<usize>,
        at: usize,
        rows: &mut [f32],
        kernel: Kernel,
    ) {
        match kernel {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                use super::avx512::TILE16;
                let (k, markers) = (self.k, b.dx.len() / LANES);
                let ws = &self.influences;
                let mut v = vs.start;
                while v + TILE16 <= vs.end {
                    // The tile loads deltas unchecked, so its slots must exist and name markers
                    // of the block; if not, the checked loop below takes over (and reports it).
                    let slots = v * k..(v + TILE16) * k;
                    // A max reduction, not a short-circuiting search: it vectorises.
                    let named = slots.end <= ws.weights.len().min(ws.markers.len())
                        && (ws.markers[slots].iter().fold(0, |a, &m| a.max(m)) as usize) < markers;
                    if !named {
                        break;
                    }
                    // SAFETY: detect() found AVX-512F; the slots were just checked; the rows
                    // hold the chunk.
                    unsafe { super::avx512::tile(self, b, v, at, 3 * CHUNK, rows) };
                    v += TILE16;
                }
                // SAFETY: `avx512::available()` found AVX2 and FMA with AVX-512F.
                unsafe { self.run_avx2(b, v..vs.end, at, rows) };
            }
            #[cfg(target_arch = "x86_64")]
            // SAFETY: detect() found the features.
            Kernel::Avx2 => unsafe { self.run_avx2(b, vs, at, rows) },
            Kernel::Portable => self.run(b, vs, at, rows),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run_avx2(&self, b: &Block, vs: std::ops::Range<usize>, at: usize, rows: &mut [f32]) {
        self.run(b, vs, at, rows)
    }

    /// One tile of at most TILE vertices: every frame of the block in lanes, then each frame's
    /// row written whole.
    #[inline(always)]
    fn run(&self, b: &Block, vs: std::ops::Range<usize>, at: usize, rows: &mut [f32]) {
        let k = self.k;
        for v in vs {
            let (mut ax, mut ay, mut az) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
            for s in v * k..(v + 1) * k {
                let w = self.influences.weights[s];
                let m = self.influences.markers[s] as usize * LANES;
                let (x, y, z) = (
                    &b.dx[m..m + LANES],
                    &b.dy[m..m + LANES],
                    &b.dz[m..m + LANES],
                );
                for f in 0..LANES {
                    ax[f] += w * x[f];
                    ay[f] += w * y[f];
                    az[f] += w * z[f];
                }
            }
            let p = self.base[v];
            for f in 0..LANES {
                ax[f] = p[0] + self.amplify * ax[f];
                ay[f] = p[1] + self.amplify * ay[f];
                az[f] = p[2] + self.amplify * az[f];
            }
            if self.head_motion {
                let h = self.heads[v];
                for f in 0..LANES {
                    let (x, y, z) = (ax[f], ay[f], az[f]);
                    let r = |i: usize| b.r[i][f];
                    let mx = r(0) * x + r(1) * y + r(2) * z + b.t[0][f];
                    let my = r(3) * x + r(4) * y + r(5) * z + b.t[1][f];
                    let mz = r(6) * x + r(7) * y + r(8) * z + b.t[2][f];
                    ax[f] += h * (mx - ax[f]);
                    ay[f] += h * (my - ay[f]);
                    az[f] += h * (mz - az[f]);
                }
            }
            let i = 3 * (v - at);
            for f in 0..LANES {
                rows[f * 3 * CHUNK + i..][..3].copy_from_slice(&[ax[f], ay[f], az[f]]);
            }
        }
    }
}

/// Normals and tangents of one deformed frame (shaders/deform.wgsl `face_normals` and
/// `vertex_normals`): area-weighted face normals and UV tangents, gathered over each vertex's
/// triangles (welded across seams), the tangent made orthogonal to the normal, w = 1. For
/// many frames of one mesh, prepare `super::normals::Normals` once instead.
pub fn normals(
    mesh: &Mesh,
    topo: &Topology,
    positions: &[[f32; 3]],
    normals: &mut [[f32; 3]],
    tangents: &mut [[f32; 4]],
) {
    super::normals::Normals::new(mesh, topo).frame(positions, normals, tangents);
}

/// Compression rates of eq. 8.33 per frame and pair: clamp(s |d0 − df| / d0, 0, 1), from the
/// markers' rest positions on the mesh and their displacements (`pairs`: marker a, marker b).
pub fn compression(
    rest: &[[f32; 3]],
    batch: &FrameBatch,
    pairs: &[[u32; 2]],
    amplify: f32,
    scale: f32,
) -> Vec<f32> {
    use glam::Vec3;
    let m = batch.markers;
    let mut out = Vec::with_capacity(batch.frames() * pairs.len());
    for f in 0..batch.frames() {
        for &[a, b] in pairs {
            let at = |i: u32| {
                Vec3::from(rest[i as usize])
                    + amplify * Vec3::from(batch.deltas[f * m + i as usize])
            };
            let d0 = Vec3::from(rest[a as usize]).distance(Vec3::from(rest[b as usize]));
            let df = at(a).distance(at(b));
            out.push(
                super::compression_rate(f64::from(d0), f64::from(df), f64::from(scale)) as f32,
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::deform::frames::HeadPose;
    use crate::deform::synthetic_influences;

    /// Every SIMD kernel gives the portable loop's positions: sizes that leave partial tiles,
    /// chunks and frame blocks, with and without the head pose. Not bit for bit: the vector
    /// kernels fuse multiply-adds where the portable loop rounds twice.
    #[test]
    fn kernels_agree_with_the_formula() {
        let (v, m, frames) = (CHUNK + 16 * 5 + 7, 13, 16 + 5);
        let base: Vec<[f32; 3]> = (0..v)
            .map(|i| {
                let t = i as f32 * 0.37;
                [t.sin(), (0.5 * t).cos(), 0.01 * (i % 97) as f32]
            })
            .collect();
        let influences = synthetic_influences(v, 4, m, 7);
        let rig = HeadRig {
            pivot: [0.1, -0.2, 0.3],
            weights: (0..v).map(|i| (i % 11) as f32 / 10.0).collect(),
        };
        let batch = FrameBatch {
            markers: m,
            deltas: (0..frames * m)
                .map(|i| {
                    let t = i as f32;
                    [
                        0.01 * (0.3 * t).sin(),
                        0.02 * (0.7 * t).cos(),
                        0.005 * t.sin(),
                    ]
                })
                .collect(),
            head: (0..frames)
                .map(|f| {
                    let q = glam::Quat::from_euler(
                        glam::EulerRot::XYZ,
                        0.02 * f as f32,
                        -0.01 * f as f32,
                        0.03,
                    );
                    HeadPose {
                        rotation: q.to_array(),
                        translation: [0.001 * f as f32, 0.0, -0.002, 0.0],
                    }
                })
                .collect(),
        };
        let kernels: Vec<Kernel> = {
            let best = Kernel::detect();
            let mut all = vec![Kernel::Portable];
            #[cfg(target_arch = "x86_64")]
            if best != Kernel::Portable {
                all.push(Kernel::Avx2);
            }
            if !all.contains(&best) {
                all.push(best);
            }
            all
        };
        for head_motion in [false, true] {
            let run = |kernel| {
                let mut out = vec![[f32::NAN; 3]; v * frames];
                positions_with(
                    kernel,
                    &base,
                    &influences,
                    &rig,
                    &batch,
                    RunOptions::positions(1.5, head_motion),
                    &mut out,
                );
                out
            };
            // The formula itself, one vertex and frame at a time (no blocks, lanes or tiles):
            // every kernel is compared with it, so the test compares something on any machine.
            let reference: Vec<[f32; 3]> = (0..frames)
                .flat_map(|f| (0..v).map(move |i| (f, i)))
                .map(|(f, i)| {
                    let k = influences.k;
                    let mut d = glam::Vec3::ZERO;
                    for s in i * k..(i + 1) * k {
                        let marker = influences.markers[s] as usize;
                        d += influences.weights[s] * glam::Vec3::from(batch.deltas[f * m + marker]);
                    }
                    let p = glam::Vec3::from(base[i]) + 1.5 * d;
                    if !head_motion {
                        return p.to_array();
                    }
                    let pose = batch.head[f];
                    let pivot = glam::Vec3::from(rig.pivot);
                    let moved = glam::Quat::from_array(pose.rotation) * (p - pivot)
                        + pivot
                        + glam::Vec3::from_slice(&pose.translation[..3]);
                    p.lerp(moved, rig.weights[i]).to_array()
                })
                .collect();
            // The largest difference from the formula (over the frames `out` holds).
            let off = |out: &[[f32; 3]]| {
                out.iter()
                    .flatten()
                    .zip(reference.iter().flatten())
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max)
            };
            for &kernel in &kernels {
                let worst = off(&run(kernel));
                assert!(worst < 1e-5, "{kernel:?} head={head_motion}: worst {worst}");
            }
            // A batch shorter than `LANE_FRAMES` runs a frame at a time, the same formula.
            for frames in 1..LANE_FRAMES {
                let short = FrameBatch {
                    markers: m,
                    deltas: batch.deltas[..frames * m].to_vec(),
                    head: batch.head[..frames].to_vec(),
                };
                let mut out = vec![[f32::NAN; 3]; v * frames];
                let opts = RunOptions::positions(1.5, head_motion);
                positions(&base, &influences, &rig, &short, opts, &mut out);
                let worst = off(&out);
                assert!(
                    worst < 1e-5,
                    "{frames} frames head={head_motion}: worst {worst}"
                );
            }
        }
        eprintln!("kernels compared with the formula: {kernels:?}, and a frame at a time");
    }

    /// A slot naming a marker the batch lacks is caught by the checked loop (the vector tile
    /// loads unchecked and must never see it).
    #[test]
    #[should_panic(expected = "out of range")]
    fn a_slot_naming_no_marker_is_caught() {
        let v = 64;
        let mut influences = synthetic_influences(v, 2, 3, 1);
        influences.markers[2 * 40] = 3;
        let batch = FrameBatch {
            markers: 3,
            deltas: vec![[0.0; 3]; 3 * 4],
            head: vec![HeadPose::IDENTITY; 4],
        };
        let rig = HeadRig {
            pivot: [0.0; 3],
            weights: vec![0.0; v],
        };
        let mut out = vec![[0.0f32; 3]; v * 4];
        positions(
            &vec![[0.0; 3]; v],
            &influences,
            &rig,
            &batch,
            RunOptions::positions(1.0, false),
            &mut out,
        );
    }
}
