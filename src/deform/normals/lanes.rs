//! The AVX-512 form of `Normals::frames`: sixteen frames at a time, one per lane. The one-frame
//! pass spends about 140 instructions a vertex on three-float vectors; here the tiles of sixteen
//! vertices a block's triangles touch are read as whole rows and transposed in registers, once
//! per sixteen frames, so each vertex's x, y and z over the frames sit in three registers; each
//! of the block's triangles is computed once with whole-register arithmetic (as the one-frame
//! pass computes a block's faces once: 2.4–3.0 of them a vertex instead of its 6 gathers),
//! summed where each vertex gathers it, and a tile's results leave through the positions
//! kernel's transpose as full vector stores. The arithmetic
//! is the one-frame pass's, operation for operation (glam's cross, dot and division, no fused
//! multiply-adds), so every lane equals it bit for bit. Written with intrinsics because no
//! library offers this kernel and the compiler does not find the layout.

use super::{gathered_triangles, FrameOfBlock};
use crate::deform::avx512::{interleave_indices, transpose, Rows, TILE16};
use crate::deform::cpu::LANES;
use crate::mesh::topology::Topology;
use rayon::prelude::*;
use std::arch::x86_64::*;

std::thread_local! {
    /// The vertices of a lane block's tiles in lanes, reused by each worker thread.
    static TILE_LANES: std::cell::RefCell<Vec<[__m512; 3]>> = const { std::cell::RefCell::new(Vec::new()) };
    /// A lane block's faces in lanes (normal, then tangent), reused by each worker thread.
    static FACE_LANES: std::cell::RefCell<Vec<[__m512; 6]>> = const { std::cell::RefCell::new(Vec::new()) };
}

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

/// Lane block `b` in every frame of `out` (frame f's positions at `positions[f · V..]`),
/// sixteen frames at a time.
///
/// # Safety
/// AVX-512F is available; `offsets` are `Normals::offsets` of the plan's mesh; `positions`
/// holds `out.len()` whole frames of its vertices, fewer than 2³¹ floats for sixteen of them;
/// each of `out`'s slices is block `b` of a frame.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn block(
    plan: &LanePlan,
    offsets: &[usize],
    b: usize,
    positions: &[[f32; 3]],
    out: &mut [FrameOfBlock],
) {
    let v = offsets.len() - 1;
    debug_assert!(positions.len() == out.len() * v && 48 * v < i32::MAX as usize);
    let mut lanes = TILE_LANES.take();
    let picks = deinterleave_indices();
    let interleave = interleave_indices();
    let count = out.first().map_or(0, |f| f.1.len());
    // Written over for each tile: rows past a short tile or group hold an earlier tile's values,
    // which are computed on and never stored.
    let rows = || Rows([[0.0; LANES]; TILE16]);
    let mut split = [rows(), rows(), rows()];
    let mut result = Tile {
        n: [rows(), rows(), rows()],
        t: [rows(), rows(), rows()],
    };
    let tiles = &plan.tiles[plan.tiles_start[b]..plan.tiles_start[b + 1]];
    lanes.resize(TILE16 * tiles.len(), [_mm512_setzero_ps(); 3]);
    let mut faces = FACE_LANES.take();
    let span = plan.faces_start[b]..plan.faces_start[b + 1];
    faces.resize(span.len(), [_mm512_setzero_ps(); 6]);
    for (g, group) in out.chunks_mut(LANES).enumerate() {
        let frames = &positions[g * LANES * v..(g * LANES + group.len()) * v];
        for (slot, &tile) in tiles.iter().enumerate() {
            if let Some(&ahead) = tiles.get(slot + PREFETCH_TILES) {
                prefetch_tile(frames, v, ahead as usize * TILE16);
            }
            let into = &mut lanes[TILE16 * slot..TILE16 * (slot + 1)];
            load_tile(frames, v, tile as usize * TILE16, &picks, &mut split, into);
        }
        // SAFETY: the plan's corners index the block's tiles' vertices, all in `lanes`.
        unsafe {
            block_faces(
                &plan.corners[span.clone()],
                &plan.terms[span.clone()],
                &lanes,
                &mut faces,
            )
        };
        for t in (0..count).step_by(TILE16) {
            let (first, len) = (b * LANE_BLOCK + t, (count - t).min(TILE16));
            // SAFETY: the plan's slots index the block's faces, all in `faces`.
            unsafe { tile(plan, offsets, &faces, first, len, &mut result) };
            store(&result, &interleave, group, t);
        }
    }
    TILE_LANES.set(lanes);
    FACE_LANES.set(faces);
}

/// Each of a block's triangles as `super::face` computes it, in every lane: its area-weighted
/// normal e1 × e2 and its UV tangent a·e1 + b·e2.
///
/// # Safety
/// `corners` index `lanes`; `faces` is as long as `corners`.
#[target_feature(enable = "avx512f")]
unsafe fn block_faces(
    corners: &[[u32; 3]],
    terms: &[[f32; 2]],
    lanes: &[[__m512; 3]],
    faces: &mut [[__m512; 6]],
) {
    let (sub, mul, add) = (_mm512_sub_ps, _mm512_mul_ps, _mm512_add_ps);
    for ((&[j0, j1, j2], &[a, b]), face) in corners.iter().zip(terms).zip(faces.iter_mut()) {
        debug_assert!((j0.max(j1).max(j2) as usize) < lanes.len());
        // SAFETY: the caller's promise, checked in debug builds.
        let (p0, p1, p2) = unsafe {
            (
                lanes.get_unchecked(j0 as usize),
                lanes.get_unchecked(j1 as usize),
                lanes.get_unchecked(j2 as usize),
            )
        };
        let (a, b) = (_mm512_set1_ps(a), _mm512_set1_ps(b));
        let e1 = [sub(p1[0], p0[0]), sub(p1[1], p0[1]), sub(p1[2], p0[2])];
        let e2 = [sub(p2[0], p0[0]), sub(p2[1], p0[1]), sub(p2[2], p0[2])];
        // glam's cross: each component a product minus a product, rounded apart.
        *face = [
            sub(mul(e1[1], e2[2]), mul(e2[1], e1[2])),
            sub(mul(e1[2], e2[0]), mul(e2[2], e1[0])),
            sub(mul(e1[0], e2[1]), mul(e2[0], e1[1])),
            add(mul(e1[0], a), mul(e2[0], b)),
            add(mul(e1[1], a), mul(e2[1], b)),
            add(mul(e1[2], a), mul(e2[2], b)),
        ];
    }
}

/// Tiles loaded ahead of the one being read: the block's tiles beyond its own vertices lie
/// anywhere in the frames, where no hardware prefetcher looks.
const PREFETCH_TILES: usize = 2;

/// Asks for the cache lines of vertices `u0..u0 + 16` in each of `frames`.
#[target_feature(enable = "avx512f")]
fn prefetch_tile(frames: &[[f32; 3]], v: usize, u0: usize) {
    let end = (u0 + TILE16).min(v);
    for frame in frames.chunks_exact(v) {
        let row = &frame[u0..end];
        let (first, last) = (
            row.as_ptr().cast::<i8>(),
            row.as_ptr_range().end.cast::<i8>(),
        );
        // A prefetch reads nothing and faults on nothing; the addresses lie in the row anyway.
        let mut at = first;
        while at < last {
            _mm_prefetch::<_MM_HINT_T0>(at);
            at = at.wrapping_add(64);
        }
        _mm_prefetch::<_MM_HINT_T0>(last.wrapping_sub(1));
    }
}

/// Vertices `u0..u0 + 16` of each of `frames` (whole frames of `v` vertices, up to sixteen)
/// into `into`, a vertex's x, y and z over the frames in three registers: each frame's row of
/// the tile read as three vectors (masked past the mesh's last vertex), split into x, y and z,
/// then the tile transposed. Rows of frames past a short group's end keep what they held, are
/// computed on and never stored.
#[target_feature(enable = "avx512f")]
fn load_tile(
    frames: &[[f32; 3]],
    v: usize,
    u0: usize,
    picks: &[[__m512i; 2]; 3],
    rows: &mut [Rows; 3],
    into: &mut [[__m512; 3]],
) {
    let floats = 3 * (v - u0).min(TILE16);
    let masks: [__mmask16; 3] = [0, 1, 2].map(|j| {
        let left = floats.saturating_sub(16 * j).min(16);
        ((1u32 << left) - 1) as __mmask16
    });
    for (f, frame) in frames.chunks_exact(v).enumerate() {
        let row = frame[u0..].as_ptr().cast::<f32>();
        // SAFETY: the masks cover only the frame's floats from vertex u0 on.
        let r: [__m512; 3] =
            [0, 1, 2].map(|j| unsafe { _mm512_maskz_loadu_ps(masks[j], row.add(16 * j)) });
        for (d, [first, second]) in picks.iter().enumerate() {
            let part = _mm512_permutex2var_ps(r[0], *first, r[1]);
            let whole = _mm512_permutex2var_ps(part, *second, r[2]);
            // SAFETY: each row of `Rows` is 16 floats at a 64-byte boundary.
            unsafe { _mm512_store_ps(rows[d].0[f].as_mut_ptr(), whole) };
        }
    }
    let by_vertex = [
        transpose(&rows[0]),
        transpose(&rows[1]),
        transpose(&rows[2]),
    ];
    for (j, lane) in into.iter_mut().enumerate() {
        *lane = [by_vertex[0][j], by_vertex[1][j], by_vertex[2][j]];
    }
}

/// Permutation indices that take component d of sixteen vertices out of their 48 floats
/// x0 y0 z0 x1 …: first from the first two vectors (floats 0–31), then the rest from the third.
#[target_feature(enable = "avx512f")]
fn deinterleave_indices() -> [[__m512i; 2]; 3] {
    let mut picks = [[[0i32; 16]; 2]; 3];
    for (d, [first, second]) in picks.iter_mut().enumerate() {
        for l in 0..16 {
            let e = (3 * l + d) as i32;
            (first[l], second[l]) = if e < 32 {
                (e, l as i32)
            } else {
                (0, 16 + e - 32)
            };
        }
    }
    // SAFETY: reads the 64 bytes of a 16-integer array.
    let load = |a: &[i32; 16]| unsafe { _mm512_loadu_si512(a.as_ptr().cast()) };
    picks.map(|[a, b]| [load(&a), load(&b)])
}

/// A tile's normals and tangents, each vertex's row of sixteen frames.
struct Tile {
    n: [Rows; 3],
    t: [Rows; 3],
}

/// Normals and tangents of vertices `v0..v0 + len` (len ≤ 16) over the group's frames into the
/// first `len` rows of `out`: each vertex's faces summed as the one-frame pass sums them, then
/// `super::finish` lane by lane.
///
/// # Safety
/// The vertices' slots index `faces`.
#[target_feature(enable = "avx512f")]
unsafe fn tile(
    plan: &LanePlan,
    offsets: &[usize],
    faces: &[[__m512; 6]],
    v0: usize,
    len: usize,
    out: &mut Tile,
) {
    let add = _mm512_add_ps;
    for i in 0..len {
        let v = v0 + i;
        let (mut n, mut t) = ([_mm512_setzero_ps(); 3], [_mm512_setzero_ps(); 3]);
        for &k in &plan.slots[offsets[v]..offsets[v + 1]] {
            debug_assert!((k as usize) < faces.len());
            // SAFETY: the caller's promise, checked in debug builds.
            let f = unsafe { faces.get_unchecked(k as usize) };
            for d in 0..3 {
                n[d] = add(n[d], f[d]);
                t[d] = add(t[d], f[3 + d]);
            }
        }
        let (n, t) = finish(n, t);
        for d in 0..3 {
            // SAFETY: each row of `Rows` is 16 floats at a 64-byte boundary.
            unsafe {
                _mm512_store_ps(out.n[d].0[i].as_mut_ptr(), n[d]);
                _mm512_store_ps(out.t[d].0[i].as_mut_ptr(), t[d]);
            }
        }
    }
}

/// glam's dot of three: (x·x' + y·y') + z·z'.
#[target_feature(enable = "avx512f")]
fn dot(a: [__m512; 3], b: [__m512; 3]) -> __m512 {
    let xy = _mm512_add_ps(_mm512_mul_ps(a[0], b[0]), _mm512_mul_ps(a[1], b[1]));
    _mm512_add_ps(xy, _mm512_mul_ps(a[2], b[2]))
}

/// x made unit where its length is above 0, divided as glam divides.
#[target_feature(enable = "avx512f")]
fn unit(x: [__m512; 3]) -> [__m512; 3] {
    let len = _mm512_sqrt_ps(dot(x, x));
    let some = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(len, _mm512_setzero_ps());
    [
        _mm512_mask_div_ps(x[0], some, x[0], len),
        _mm512_mask_div_ps(x[1], some, x[1], len),
        _mm512_mask_div_ps(x[2], some, x[2], len),
    ]
}

/// `super::finish` in every lane.
#[target_feature(enable = "avx512f")]
fn finish(n: [__m512; 3], t: [__m512; 3]) -> ([__m512; 3], [__m512; 3]) {
    let n = unit(n);
    let along = dot(n, t);
    let t = [
        _mm512_sub_ps(t[0], _mm512_mul_ps(n[0], along)),
        _mm512_sub_ps(t[1], _mm512_mul_ps(n[1], along)),
        _mm512_sub_ps(t[2], _mm512_mul_ps(n[2], along)),
    ];
    (n, unit(t))
}

/// The tile's rows into each live frame's slices from vertex `at` of the block: xyz and xyz1,
/// full vector stores for a whole tile, float by float for the block's last few vertices.
#[target_feature(enable = "avx512f")]
fn store(
    tile: &Tile,
    (pick_xy, pick_z): &([__m512i; 3], [__m512i; 3]),
    group: &mut [FrameOfBlock],
    at: usize,
) {
    let [nx, ny, nz] = [
        transpose(&tile.n[0]),
        transpose(&tile.n[1]),
        transpose(&tile.n[2]),
    ];
    let [tx, ty, tz] = [
        transpose(&tile.t[0]),
        transpose(&tile.t[1]),
        transpose(&tile.t[2]),
    ];
    let one = _mm512_set1_ps(1.0);
    for (f, (_, ns, ts)) in group.iter_mut().enumerate() {
        let len = (ns.len() - at).min(TILE16);
        let mut normal = [_mm512_setzero_ps(); 3];
        for (j, (ixy, iz)) in pick_xy.iter().zip(pick_z).enumerate() {
            let xy = _mm512_permutex2var_ps(nx[f], *ixy, ny[f]);
            normal[j] = _mm512_permutex2var_ps(xy, *iz, nz[f]);
        }
        let tangent = interleave4([tx[f], ty[f], tz[f], one]);
        if len == TILE16 {
            let (ns, ts) = (&mut ns[at..at + TILE16], &mut ts[at..at + TILE16]);
            for j in 0..3 {
                // SAFETY: the 16 normals hold 48 floats.
                unsafe { _mm512_storeu_ps(ns.as_mut_ptr().cast::<f32>().add(16 * j), normal[j]) };
            }
            for (j, r) in tangent.iter().enumerate() {
                // SAFETY: the 16 tangents hold 64 floats.
                unsafe { _mm512_storeu_ps(ts.as_mut_ptr().cast::<f32>().add(16 * j), *r) };
            }
        } else {
            let (mut n, mut t) = ([[0.0f32; 16]; 3], [[0.0f32; 16]; 4]);
            for j in 0..3 {
                // SAFETY: writes the 64 bytes of a 16-float array.
                unsafe { _mm512_storeu_ps(n[j].as_mut_ptr(), normal[j]) };
            }
            for j in 0..4 {
                // SAFETY: as above.
                unsafe { _mm512_storeu_ps(t[j].as_mut_ptr(), tangent[j]) };
            }
            let (n, t) = (n.as_flattened(), t.as_flattened());
            for i in 0..len {
                ns[at + i] = [n[3 * i], n[3 * i + 1], n[3 * i + 2]];
                ts[at + i] = [t[4 * i], t[4 * i + 1], t[4 * i + 2], t[4 * i + 3]];
            }
        }
    }
}

/// Sixteen x, y, z and w into 64 floats x0 y0 z0 w0 x1 …: two rounds of unpacking give each
/// 128-bit lane one vertex (vertices 4q + r in register r), two of lane exchanges order them.
#[target_feature(enable = "avx512f")]
fn interleave4([x, y, z, w]: [__m512; 4]) -> [__m512; 4] {
    let (xz_lo, xz_hi) = (_mm512_unpacklo_ps(x, z), _mm512_unpackhi_ps(x, z));
    let (yw_lo, yw_hi) = (_mm512_unpacklo_ps(y, w), _mm512_unpackhi_ps(y, w));
    let r0 = _mm512_unpacklo_ps(xz_lo, yw_lo);
    let r1 = _mm512_unpackhi_ps(xz_lo, yw_lo);
    let r2 = _mm512_unpacklo_ps(xz_hi, yw_hi);
    let r3 = _mm512_unpackhi_ps(xz_hi, yw_hi);
    let (u0, u1) = (
        _mm512_shuffle_f32x4::<0x44>(r0, r1),
        _mm512_shuffle_f32x4::<0x44>(r2, r3),
    );
    let (u2, u3) = (
        _mm512_shuffle_f32x4::<0xEE>(r0, r1),
        _mm512_shuffle_f32x4::<0xEE>(r2, r3),
    );
    [
        _mm512_shuffle_f32x4::<0x88>(u0, u1),
        _mm512_shuffle_f32x4::<0xDD>(u0, u1),
        _mm512_shuffle_f32x4::<0x88>(u2, u3),
        _mm512_shuffle_f32x4::<0xDD>(u2, u3),
    ]
}
