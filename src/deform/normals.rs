//! CPU normals and tangents of deformed frames (the reference of shaders/deform.wgsl
//! `face_normals` and `vertex_normals`), prepared once per mesh: what does not change between
//! frames (the triangles each block of vertices gathers, copied with their UV terms into the
//! block's own list) is computed once. A block's faces are computed into a per-thread buffer
//! that stays in cache and gathered at once, so no frame-sized face buffer goes to memory and
//! back, and a frame allocates nothing; a batch runs every frame through a block while its
//! lists are in cache (the gather is the same for every frame); on AVX-512 or AVX2, sixteen
//! frames at a time in lanes (`lanes`).

#[cfg(target_arch = "x86_64")]
mod lanes;

use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use glam::Vec3A;
use rayon::prelude::*;

/// Vertices per task: small enough to share a 10 k-vertex frame between threads and keep a
/// block's faces in cache, large enough that a task outweighs its scheduling.
const CHUNK: usize = 2048;

std::thread_local! {
    /// A block's faces, reused by each worker thread across blocks and frames.
    static BLOCK_FACES: std::cell::RefCell<Vec<[Vec3A; 2]>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A mesh's normals and tangents, ready to run on any number of deformed frames.
pub struct Normals<'a> {
    topo: &'a Topology,
    /// Block `b` of `CHUNK` vertices gathers the triangles `block_start[b]..block_start[b + 1]`
    /// of `corners` and `tangent_terms` (each triangle once per block that gathers it).
    block_start: Vec<usize>,
    corners: Vec<[u32; 3]>,
    /// Per triangle (a, b): its UV tangent is a·e1 + b·e2 for edges e1 = p1 − p0, e2 = p2 − p0
    /// (the solve of the UV parallelogram, its sign kept; 0, 0 where the UVs are degenerate).
    tangent_terms: Vec<[f32; 2]>,
    /// Vertex `v`'s triangles as indices into its block's list:
    /// `local[offsets[v]..offsets[v + 1]]`.
    local: Vec<u32>,
    offsets: Vec<usize>,
    /// The sixteen-frame path's lists and the widest kernel the processor runs them with, where
    /// it has AVX-512 or AVX2.
    #[cfg(target_arch = "x86_64")]
    lanes: Option<(lanes::Kernel, lanes::LanePlan)>,
}

/// A kernel of `lanes`, on the processors that have them.
#[cfg(target_arch = "x86_64")]
type LaneKernel = lanes::Kernel;
#[cfg(not(target_arch = "x86_64"))]
type LaneKernel = std::convert::Infallible;

/// One frame's positions, and a block's normals and tangents in that frame.
type FrameOfBlock<'p, 'o> = (&'p [[f32; 3]], &'o mut [[f32; 3]], &'o mut [[f32; 4]]);

/// Triangle `t`'s area-weighted normal (e1 × e2) and UV tangent at `positions`.
#[inline]
fn face(positions: &[[f32; 3]], t: [u32; 3], [a, b]: [f32; 2]) -> [Vec3A; 2] {
    let p0 = Vec3A::from(positions[t[0] as usize]);
    let e1 = Vec3A::from(positions[t[1] as usize]) - p0;
    let e2 = Vec3A::from(positions[t[2] as usize]) - p0;
    [e1.cross(e2), e1 * a + e2 * b]
}

/// The unit normal and the unit tangent orthogonal to it (w = 1) from their sums.
#[inline(always)]
fn finish(mut n: Vec3A, mut t: Vec3A) -> ([f32; 3], [f32; 4]) {
    // Divided as the shader divides (a reciprocal's rounding shows in the tangents that lie
    // nearly along the normal: 4.5e-5 off the GPU's on a million vertices).
    let len = n.length();
    if len > 0.0 {
        n /= len;
    }
    t -= n * n.dot(t);
    let tl = t.length();
    if tl > 0.0 {
        t /= tl;
    }
    (n.to_array(), [t.x, t.y, t.z, 1.0])
}

impl<'a> Normals<'a> {
    /// Prepares `mesh` (its triangles and UVs; without UVs the tangents are 0 before the
    /// orthogonalisation) with its `topo`'s vertex → triangle gather.
    pub fn new(mesh: &'a Mesh, topo: &'a Topology) -> Normals<'a> {
        let uv = |i: u32| {
            mesh.uvs
                .as_ref()
                .map_or(glam::Vec2::ZERO, |u| glam::Vec2::from(u[i as usize]))
        };
        let tangent_terms: Vec<[f32; 2]> = mesh
            .triangles
            .par_iter()
            .map(|t| {
                let (d1, d2) = (uv(t[1]) - uv(t[0]), uv(t[2]) - uv(t[0]));
                let det = d1.x * d2.y - d2.x * d1.y;
                if det.abs() > 1e-20 {
                    [d2.y * det.signum(), -d1.y * det.signum()]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        // Per block: the distinct triangles its vertices gather, and each vertex's gather as
        // indices into that list.
        let v = mesh.vertex_count();
        let blocks: Vec<(Vec<u32>, Vec<u32>)> = (0..v.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| gathered_triangles(topo, c * CHUNK..((c + 1) * CHUNK).min(v)))
            .collect();
        let mut block_start = vec![0usize];
        let (mut corners, mut terms, mut local) = (Vec::new(), Vec::new(), Vec::new());
        for (tris, l) in blocks {
            corners.extend(tris.iter().map(|&t| mesh.triangles[t as usize]));
            terms.extend(tris.iter().map(|&t| tangent_terms[t as usize]));
            block_start.push(corners.len());
            local.extend(l);
        }
        let mut offsets = Vec::with_capacity(v + 1);
        offsets.push(0);
        for u in 0..v {
            offsets.push(offsets[u] + topo.triangles_of(u as u32).len());
        }
        Normals {
            topo,
            #[cfg(target_arch = "x86_64")]
            lanes: lanes::Kernel::available().first().map(|&k| {
                (
                    k,
                    lanes::LanePlan::new(&mesh.triangles, &tangent_terms, topo),
                )
            }),
            block_start,
            corners,
            tangent_terms: terms,
            local,
            offsets,
        }
    }

    /// Vertices per frame.
    pub fn vertex_count(&self) -> usize {
        self.topo.weld.len()
    }

    /// One frame: area-weighted face normals and UV tangents gathered over each vertex's
    /// triangles (welded across seams), the normal made unit, the tangent made orthogonal to
    /// it and unit, w = 1. Allocates nothing.
    pub fn frame(
        &mut self,
        positions: &[[f32; 3]],
        normals: &mut [[f32; 3]],
        tangents: &mut [[f32; 4]],
    ) {
        let v = self.vertex_count();
        assert!(
            positions.len() == v && normals.len() == v && tangents.len() == v,
            "one frame of {v} vertices"
        );
        normals
            .par_chunks_mut(CHUNK)
            .zip(tangents.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (ns, ts))| self.block(c, &mut [(positions, ns, ts)]));
    }

    /// `frame` through the portable loops whatever the processor has, so a test compares each
    /// kernel with them.
    #[cfg(test)]
    fn frame_portable(
        &mut self,
        positions: &[[f32; 3]],
        normals: &mut [[f32; 3]],
        tangents: &mut [[f32; 4]],
    ) {
        normals
            .chunks_mut(CHUNK)
            .zip(tangents.chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (ns, ts))| self.block_portable(c, &mut [(positions, ns, ts)]));
    }

    /// Block `c`'s vertices in each of `frames` (a frame's positions, the block's normals and
    /// tangents in it), one frame after another while the block's lists are in cache.
    fn block(&self, c: usize, frames: &mut [FrameOfBlock]) {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            // SAFETY: the processor has the features, checked just above.
            return unsafe { self.block_avx2(c, frames) };
        }
        self.block_portable(c, frames)
    }

    /// `block` compiled for AVX2 and FMA: the face and gather loops vectorise wider.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn block_avx2(&self, c: usize, frames: &mut [FrameOfBlock]) {
        self.block_portable(c, frames)
    }

    /// Plain indexed loops with the faces buffer taken out of its thread-local: an iterator
    /// adaptor or a closure here compiles as a function of its own, without the AVX2 and FMA
    /// of `block_avx2` (perf showed the face loop as a separate SSE `fold`).
    #[inline(always)]
    fn block_portable(&self, c: usize, frames: &mut [FrameOfBlock]) {
        let span = self.block_start[c]..self.block_start[c + 1];
        let (corners, terms) = (&self.corners[span.clone()], &self.tangent_terms[span]);
        let first = c * CHUNK;
        let mut faces = BLOCK_FACES.take();
        faces.resize(corners.len(), [Vec3A::ZERO; 2]);
        for (positions, ns, ts) in frames.iter_mut() {
            for k in 0..corners.len() {
                faces[k] = face(positions, corners[k], terms[k]);
            }
            for i in 0..ns.len() {
                let (mut n, mut t) = (Vec3A::ZERO, Vec3A::ZERO);
                let v = first + i;
                for &k in &self.local[self.offsets[v]..self.offsets[v + 1]] {
                    let [fn_, ft] = faces[k as usize];
                    n += fn_;
                    t += ft;
                }
                (ns[i], ts[i]) = finish(n, t);
            }
        }
        BLOCK_FACES.set(faces);
    }

    /// Every frame of `positions` (`[frame][vertex]`) into `normals` and `tangents` laid out
    /// the same way. Where the processor has AVX-512 or AVX2, sixteen frames run at once, one
    /// per lane (`lanes`), and give the one-frame pass's results bit for bit.
    pub fn frames(
        &mut self,
        positions: &[[f32; 3]],
        normals: &mut [[f32; 3]],
        tangents: &mut [[f32; 4]],
    ) {
        #[cfg(target_arch = "x86_64")]
        let kernel = self.lanes.as_ref().map(|l| l.0);
        #[cfg(not(target_arch = "x86_64"))]
        let kernel = None;
        self.frames_by(kernel, positions, normals, tangents);
    }

    /// `frames` through `kernel`'s lanes, or one frame at a time through `block` with none (or
    /// where the processor lacks the kernel's features); true where the lanes ran.
    fn frames_by(
        &self,
        kernel: Option<LaneKernel>,
        positions: &[[f32; 3]],
        normals: &mut [[f32; 3]],
        tangents: &mut [[f32; 4]],
    ) -> bool {
        let v = self.vertex_count().max(1);
        assert!(
            positions.len().is_multiple_of(v)
                && normals.len() == positions.len()
                && tangents.len() == positions.len(),
            "whole frames of {v} vertices"
        );
        #[cfg(target_arch = "x86_64")]
        if let (Some(kernel), Some((_, plan))) = (kernel, self.lanes.as_ref()) {
            if kernel.runs_here() && 48 * v < i32::MAX as usize {
                let jobs = block_jobs(lanes::LANE_BLOCK, v, positions, normals, tangents);
                jobs.into_par_iter().enumerate().for_each(|(b, mut job)| {
                    // SAFETY: the processor runs `kernel` (checked above), and `plan` was made
                    // with these offsets' mesh;
                    // `positions` holds the jobs' whole frames (checked above), few enough
                    // floats for sixteen of them; job b holds lane block b of each frame.
                    unsafe {
                        lanes::block(
                            kernel,
                            lanes::Job {
                                plan,
                                offsets: &self.offsets,
                                b,
                                positions,
                                out: &mut job,
                            },
                        )
                    }
                });
                return true;
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = kernel;
        block_jobs(CHUNK, v, positions, normals, tangents)
            .into_par_iter()
            .enumerate()
            .for_each(|(c, mut job)| self.block(c, &mut job));
        false
    }
}

/// The distinct triangles `vertices` gather (sorted), and each vertex's gather, in
/// `Topology::triangles_of`'s order, as indices into them.
fn gathered_triangles(topo: &Topology, vertices: std::ops::Range<usize>) -> (Vec<u32>, Vec<u32>) {
    let gathers = || vertices.clone().map(|u| topo.triangles_of(u as u32));
    let mut tris: Vec<u32> = gathers().flatten().copied().collect();
    tris.sort_unstable();
    tris.dedup();
    let local = gathers()
        .flatten()
        .map(|t| tris.binary_search(t).unwrap_or(0) as u32)
        .collect();
    (tris, local)
}

/// Per block of `size` vertices, its slice of every frame (blocks run in parallel, frames in
/// turn).
fn block_jobs<'p, 'o>(
    size: usize,
    v: usize,
    positions: &'p [[f32; 3]],
    normals: &'o mut [[f32; 3]],
    tangents: &'o mut [[f32; 4]],
) -> Vec<Vec<FrameOfBlock<'p, 'o>>> {
    let mut jobs: Vec<Vec<FrameOfBlock>> = (0..v.div_ceil(size)).map(|_| Vec::new()).collect();
    for ((p, n), t) in positions
        .chunks(v)
        .zip(normals.chunks_mut(v))
        .zip(tangents.chunks_mut(v))
    {
        for (c, (ns, ts)) in n.chunks_mut(size).zip(t.chunks_mut(size)).enumerate() {
            jobs[c].push((p, ns, ts));
        }
    }
    jobs
}

#[cfg(test)]
mod tests;
