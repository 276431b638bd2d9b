//! The batch form of `Normals::frames`: sixteen frames at a time, one per lane, in one AVX-512
//! register or two AVX2 registers a value. The one-frame pass spends about 140 instructions a
//! vertex on three-float vectors; here the tiles of sixteen vertices a block's triangles touch
//! are read as whole rows and transposed in registers, once per sixteen frames, so each
//! vertex's x, y and z over the frames sit in three values; each of the block's triangles is
//! computed once with whole-register arithmetic (as the one-frame pass computes a block's faces
//! once: 2.4–3.0 of them a vertex instead of its 6 gathers), summed where each vertex gathers
//! it, and a tile's results leave transposed back as full vector stores. The arithmetic is the
//! one-frame pass's, operation for operation (glam's cross, dot and division, no fused
//! multiply-adds), so every lane equals it bit for bit. The kernel below is written once over
//! `Isa`; `avx512` and `avx2` hold what differs (the registers and the moves between the frames'
//! layout and the lanes). Written with intrinsics because no library offers this kernel and the
//! compiler does not find the layout.

mod avx2;
mod avx512;

use super::{gathered_triangles, FrameOfBlock};
use crate::deform::avx512::{Rows, TILE16};
use crate::deform::cpu::LANES;
use crate::mesh::topology::Topology;
use rayon::prelude::*;
use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};

/// Vertices per lane block (a task), a multiple of 16: a block's tiles in lanes (3 KB a tile,
/// its own and those its triangles reach into) stay in the core's L2 cache while its triangles
/// read them.
pub(super) const LANE_BLOCK: usize = 512;

/// The sixteen-frame path's own lists, per block of `LANE_BLOCK` vertices: the tiles of sixteen
/// vertices (by index) its triangles touch, each of its triangles once with its corners as
/// indices into those tiles' vertices (`16 · tile slot + u mod 16`) and its UV tangent terms,
/// and each vertex's triangles in `Topology::triangles_of`'s order (the one-frame pass's sum).
pub(super) struct LanePlan {
    tiles_start: Vec<usize>,
    tiles: Vec<u32>,
    faces_start: Vec<usize>,
    corners: Vec<[u32; 3]>,
    terms: Vec<[f32; 2]>,
    /// Vertex v's triangles, into its block's faces: `slots[offsets[v]..offsets[v + 1]]` with
    /// `Normals::offsets` (the same counts).
    slots: Vec<u32>,
}

/// One lane block's tiles, triangles' corners, their tangent terms and its vertices' slots.
type BlockLists = (Vec<u32>, Vec<[u32; 3]>, Vec<[f32; 2]>, Vec<u32>);

impl LanePlan {
    /// From the mesh's triangles, each one's tangent terms, and the vertex → triangle gather.
    pub(super) fn new(triangles: &[[u32; 3]], terms: &[[f32; 2]], topo: &Topology) -> LanePlan {
        const _: () = assert!(LANE_BLOCK.is_multiple_of(TILE16));
        let v = topo.weld.len();
        let tile = TILE16 as u32;
        let blocks: Vec<BlockLists> = (0..v.div_ceil(LANE_BLOCK))
            .into_par_iter()
            .map(|b| {
                let vertices = b * LANE_BLOCK..((b + 1) * LANE_BLOCK).min(v);
                let (faces, slots) = gathered_triangles(topo, vertices);
                let mut tiles: Vec<u32> = faces
                    .iter()
                    .flat_map(|&f| triangles[f as usize])
                    .map(|u| u / tile)
                    .collect();
                tiles.sort_unstable();
                tiles.dedup();
                let at =
                    |u: u32| tiles.binary_search(&(u / tile)).unwrap_or(0) as u32 * tile + u % tile;
                let corners: Vec<[u32; 3]> = faces
                    .iter()
                    .map(|&f| triangles[f as usize].map(at))
                    .collect();
                let terms: Vec<[f32; 2]> = faces.iter().map(|&f| terms[f as usize]).collect();
                (tiles, corners, terms, slots)
            })
            .collect();
        // Sized exactly (a million vertices' lists are some 80 MB), each block's freed as it is
        // copied in.
        let total = |len: fn(&BlockLists) -> usize| blocks.iter().map(len).sum::<usize>();
        let faces = total(|b| b.1.len());
        let mut plan = LanePlan {
            tiles_start: Vec::with_capacity(blocks.len() + 1),
            tiles: Vec::with_capacity(total(|b| b.0.len())),
            faces_start: Vec::with_capacity(blocks.len() + 1),
            corners: Vec::with_capacity(faces),
            terms: Vec::with_capacity(faces),
            slots: Vec::with_capacity(total(|b| b.3.len())),
        };
        plan.tiles_start.push(0);
        plan.faces_start.push(0);
        for (tiles, corners, terms, slots) in blocks {
            plan.tiles.extend(tiles);
            plan.tiles_start.push(plan.tiles.len());
            plan.corners.extend(corners);
            plan.terms.extend(terms);
            plan.faces_start.push(plan.corners.len());
            plan.slots.extend(slots);
        }
        plan
    }
}

/// The lanes the processor offers the batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kernel {
    /// Sixteen frames in one 512-bit register.
    Avx512,
    /// Sixteen frames in two 256-bit registers.
    Avx2,
}

impl Kernel {
    /// Every kernel this processor runs, the widest first.
    pub(super) fn available() -> Vec<Kernel> {
        [Kernel::Avx512, Kernel::Avx2]
            .into_iter()
            .filter(|k| k.runs_here())
            .collect()
    }

    /// Whether this processor has the kernel's features.
    pub(super) fn runs_here(self) -> bool {
        match self {
            Kernel::Avx512 => is_x86_feature_detected!("avx512f"),
            Kernel::Avx2 => is_x86_feature_detected!("avx2"),
        }
    }

    /// The kernel's name, as the tests report it.
    #[cfg(test)]
    pub(super) fn name(self) -> &'static str {
        match self {
            Kernel::Avx512 => "AVX-512, sixteen frames in lanes",
            Kernel::Avx2 => "AVX2, sixteen frames in two registers' lanes",
        }
    }
}

/// Lane block `b` of every frame of `out` (frame f's positions at `positions[f · V..]`, each
/// of `out`'s slices block `b` of a frame), with the plan and `Normals::offsets` of its mesh.
pub(super) struct Job<'j, 'p, 'o> {
    pub(super) plan: &'j LanePlan,
    pub(super) offsets: &'j [usize],
    pub(super) b: usize,
    pub(super) positions: &'p [[f32; 3]],
    pub(super) out: &'j mut [FrameOfBlock<'p, 'o>],
}

/// Runs `job`, sixteen frames at a time.
///
/// # Safety
/// The processor has `kernel`'s features (one of `Kernel::available`); the job's offsets are
/// its plan's mesh's; its positions hold `out.len()` whole frames of that mesh's vertices,
/// fewer than 2³¹ floats for sixteen of them.
pub(super) unsafe fn block(kernel: Kernel, job: Job) {
    let v = job.offsets.len() - 1;
    debug_assert!(job.positions.len() == job.out.len() * v && 48 * v < i32::MAX as usize);
    // SAFETY: the caller's promise: the processor has the kernel's features, and the lists,
    // frames and slices are as each kernel needs them.
    unsafe {
        match kernel {
            Kernel::Avx512 => avx512::block(job),
            Kernel::Avx2 => avx2::block(job),
        }
    }
}

/// Sixteen frames of one float in registers, and the moves between the frames' `[frame][vertex]`
/// layout and the lanes: what AVX-512 and AVX2 do differently. A value of a type that implements
/// it is made only where the processor has its features, and every function here is inlined
/// into the kernel compiled for them.
trait Isa: Copy {
    /// Sixteen floats, one per frame.
    type R: Copy + 'static;
    /// What `load_tile` and `store` reuse across a block's tiles (permutation indices, rows).
    type Scratch;
    fn scratch(self) -> Self::Scratch;
    fn zero(self) -> Self::R;
    fn splat(self, x: f32) -> Self::R;
    fn add(self, a: Self::R, b: Self::R) -> Self::R;
    fn sub(self, a: Self::R, b: Self::R) -> Self::R;
    fn mul(self, a: Self::R, b: Self::R) -> Self::R;
    fn sqrt(self, a: Self::R) -> Self::R;
    /// x / len in the lanes where len > 0, x in the others.
    fn div_where_positive(self, x: Self::R, len: Self::R) -> Self::R;
    /// `r` into row `i` of `rows` (sixteen floats at a 64-byte boundary).
    fn store_row(self, rows: &mut Rows, i: usize, r: Self::R);
    /// Column c of `rows` (16 × 16) as value c.
    fn transpose(self, rows: &Rows) -> [Self::R; 16];
    /// Tile `at` (its first vertex and the group's frames) into `into`, a vertex's x, y and z
    /// over the frames in three values. Rows of frames past a short group's end keep what they
    /// held, are computed on and never stored.
    ///
    /// # Safety
    /// None beyond holding `self`, which proves the processor's features: this and `store` are
    /// compiled for them, and Rust lets only unsafe trait methods be.
    unsafe fn load_tile(self, at: TileAt, scratch: &mut Self::Scratch, into: &mut [[Self::R; 3]]);
    /// The tile's rows into each live frame's slices from vertex `at` of the block: xyz and
    /// xyz1, full vector stores for a whole tile, float by float for the block's last few.
    ///
    /// # Safety
    /// As `load_tile`'s.
    unsafe fn store(
        self,
        tile: &Tile,
        scratch: &Self::Scratch,
        group: &mut [FrameOfBlock],
        at: usize,
    );
    /// The worker threads' buffers, reused across blocks.
    fn buffers(self) -> &'static std::thread::LocalKey<std::cell::RefCell<Buffers<Self::R>>>;
}

/// Vertices `u0..u0 + 16` in each of `frames` (whole frames of `v` vertices, up to sixteen).
#[derive(Clone, Copy)]
struct TileAt<'p> {
    frames: &'p [[f32; 3]],
    v: usize,
    u0: usize,
}

/// A lane block's tiles' vertices in lanes, and its faces in lanes (normal, then tangent).
type Buffers<R> = (Vec<[R; 3]>, Vec<[R; 6]>);

/// A tile's normals and tangents, each vertex's row of sixteen frames.
struct Tile {
    n: [Rows; 3],
    t: [Rows; 3],
}

/// `block` for one instruction set, inlined into its entry point.
#[inline(always)]
fn run<I: Isa>(isa: I, job: Job) {
    let Job {
        plan,
        offsets,
        b,
        positions,
        out,
    } = job;
    let v = offsets.len() - 1;
    let (mut lanes, mut faces) = isa.buffers().take();
    let mut scratch = isa.scratch();
    let count = out.first().map_or(0, |f| f.1.len());
    // Written over for each tile: rows past a short tile hold an earlier tile's values, which
    // are computed on and never stored.
    let rows = || Rows([[0.0; LANES]; TILE16]);
    let mut result = Tile {
        n: [rows(), rows(), rows()],
        t: [rows(), rows(), rows()],
    };
    let tiles = &plan.tiles[plan.tiles_start[b]..plan.tiles_start[b + 1]];
    lanes.resize(TILE16 * tiles.len(), [isa.zero(); 3]);
    let span = plan.faces_start[b]..plan.faces_start[b + 1];
    faces.resize(span.len(), [isa.zero(); 6]);
    for (g, group) in out.chunks_mut(LANES).enumerate() {
        let frames = &positions[g * LANES * v..(g * LANES + group.len()) * v];
        for (slot, &tile) in tiles.iter().enumerate() {
            if let Some(&ahead) = tiles.get(slot + PREFETCH_TILES) {
                prefetch_tile(frames, v, ahead as usize * TILE16);
            }
            let into = &mut lanes[TILE16 * slot..TILE16 * (slot + 1)];
            let u0 = tile as usize * TILE16;
            // SAFETY: holding `isa` proves its features (`Isa::load_tile`).
            unsafe { isa.load_tile(TileAt { frames, v, u0 }, &mut scratch, into) };
        }
        block_faces(
            isa,
            &plan.corners[span.clone()],
            &plan.terms[span.clone()],
            &lanes,
            &mut faces,
        );
        for t in (0..count).step_by(TILE16) {
            let (first, len) = (b * LANE_BLOCK + t, (count - t).min(TILE16));
            tile(isa, plan, offsets, &faces, first, len, &mut result);
            // SAFETY: as above.
            unsafe { isa.store(&result, &scratch, group, t) };
        }
    }
    isa.buffers().set((lanes, faces));
}

/// Each of a block's triangles as `super::face` computes it, in every lane: its area-weighted
/// normal e1 × e2 and its UV tangent a·e1 + b·e2.
#[inline(always)]
fn block_faces<I: Isa>(
    isa: I,
    corners: &[[u32; 3]],
    terms: &[[f32; 2]],
    lanes: &[[I::R; 3]],
    faces: &mut [[I::R; 6]],
) {
    // Plain method calls, no closures: a closure compiles as a function of its own, outside the
    // entry point's target features.
    let i = isa;
    for ((&[j0, j1, j2], &[a, b]), face) in corners.iter().zip(terms).zip(faces.iter_mut()) {
        // The plan's corners index the block's tiles' vertices, all in `lanes`.
        let (p0, p1, p2) = (lanes[j0 as usize], lanes[j1 as usize], lanes[j2 as usize]);
        let (a, b) = (i.splat(a), i.splat(b));
        let e1 = [
            i.sub(p1[0], p0[0]),
            i.sub(p1[1], p0[1]),
            i.sub(p1[2], p0[2]),
        ];
        let e2 = [
            i.sub(p2[0], p0[0]),
            i.sub(p2[1], p0[1]),
            i.sub(p2[2], p0[2]),
        ];
        // glam's cross: each component a product minus a product, rounded apart.
        *face = [
            i.sub(i.mul(e1[1], e2[2]), i.mul(e2[1], e1[2])),
            i.sub(i.mul(e1[2], e2[0]), i.mul(e2[2], e1[0])),
            i.sub(i.mul(e1[0], e2[1]), i.mul(e2[0], e1[1])),
            i.add(i.mul(e1[0], a), i.mul(e2[0], b)),
            i.add(i.mul(e1[1], a), i.mul(e2[1], b)),
            i.add(i.mul(e1[2], a), i.mul(e2[2], b)),
        ];
    }
}

/// Tiles loaded ahead of the one being read: the block's tiles beyond its own vertices lie
/// anywhere in the frames, where no hardware prefetcher looks.
const PREFETCH_TILES: usize = 2;

/// Asks for the cache lines of vertices `u0..u0 + 16` in each of `frames`.
#[inline(always)]
fn prefetch_tile(frames: &[[f32; 3]], v: usize, u0: usize) {
    let end = (u0 + TILE16).min(v);
    for frame in frames.chunks_exact(v) {
        let row = &frame[u0..end];
        let (first, last) = (
            row.as_ptr().cast::<i8>(),
            row.as_ptr_range().end.cast::<i8>(),
        );
        // SAFETY: a prefetch reads nothing and faults on nothing, and SSE, which it needs, is
        // part of every x86-64 processor; the addresses lie in the row anyway.
        unsafe {
            let mut at = first;
            while at < last {
                _mm_prefetch::<_MM_HINT_T0>(at);
                at = at.wrapping_add(64);
            }
            _mm_prefetch::<_MM_HINT_T0>(last.wrapping_sub(1));
        }
    }
}

/// Normals and tangents of vertices `v0..v0 + len` (len ≤ 16) over the group's frames into the
/// first `len` rows of `out`: each vertex's faces summed as the one-frame pass sums them, then
/// `super::finish` lane by lane.
#[inline(always)]
fn tile<I: Isa>(
    isa: I,
    plan: &LanePlan,
    offsets: &[usize],
    faces: &[[I::R; 6]],
    v0: usize,
    len: usize,
    out: &mut Tile,
) {
    for i in 0..len {
        let v = v0 + i;
        let (mut n, mut t) = ([isa.zero(); 3], [isa.zero(); 3]);
        // The plan's slots index the block's faces, all in `faces`.
        for &k in &plan.slots[offsets[v]..offsets[v + 1]] {
            let f = &faces[k as usize];
            for d in 0..3 {
                n[d] = isa.add(n[d], f[d]);
                t[d] = isa.add(t[d], f[3 + d]);
            }
        }
        let (n, t) = finish(isa, n, t);
        for d in 0..3 {
            isa.store_row(&mut out.n[d], i, n[d]);
            isa.store_row(&mut out.t[d], i, t[d]);
        }
    }
}

/// A tile's normals and tangents by frame: value f of each component holds frame f's sixteen
/// vertices (normal x, y, z, then tangent x, y, z).
#[inline(always)]
fn by_frame<I: Isa>(isa: I, tile: &Tile) -> [[I::R; 16]; 6] {
    [
        isa.transpose(&tile.n[0]),
        isa.transpose(&tile.n[1]),
        isa.transpose(&tile.n[2]),
        isa.transpose(&tile.t[0]),
        isa.transpose(&tile.t[1]),
        isa.transpose(&tile.t[2]),
    ]
}

/// glam's dot of three: (x·x' + y·y') + z·z'.
#[inline(always)]
fn dot<I: Isa>(isa: I, a: [I::R; 3], b: [I::R; 3]) -> I::R {
    let xy = isa.add(isa.mul(a[0], b[0]), isa.mul(a[1], b[1]));
    isa.add(xy, isa.mul(a[2], b[2]))
}

/// x made unit where its length is above 0, divided as glam divides.
#[inline(always)]
fn unit<I: Isa>(isa: I, x: [I::R; 3]) -> [I::R; 3] {
    let len = isa.sqrt(dot(isa, x, x));
    [
        isa.div_where_positive(x[0], len),
        isa.div_where_positive(x[1], len),
        isa.div_where_positive(x[2], len),
    ]
}

/// `super::finish` in every lane.
#[inline(always)]
fn finish<I: Isa>(isa: I, n: [I::R; 3], t: [I::R; 3]) -> ([I::R; 3], [I::R; 3]) {
    let n = unit(isa, n);
    let along = dot(isa, n, t);
    let t = [
        isa.sub(t[0], isa.mul(n[0], along)),
        isa.sub(t[1], isa.mul(n[1], along)),
        isa.sub(t[2], isa.mul(n[2], along)),
    ];
    (n, unit(isa, t))
}
