//! The sixteen frames of `Isa` in one AVX-512 register: each frame's row of a tile is read as
//! three vectors, split into x, y and z and transposed by the positions kernel's transpose; the
//! results leave by the same transpose and permutations.

use super::{Buffers, FrameOfBlock, Isa, Job, Tile, TileAt};
use crate::deform::avx512::{interleave_indices, transpose, Rows, TILE16};
use crate::deform::cpu::LANES;
use std::arch::x86_64::*;
use std::cell::RefCell;
use std::thread::LocalKey;

std::thread_local! {
    /// A lane block's tiles' vertices and faces in lanes, reused by each worker thread.
    static BUFFERS: RefCell<Buffers<__m512>> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Proof that the processor has AVX-512F: made only inside `block`, whose caller checked.
#[derive(Clone, Copy)]
struct Avx512(());

/// `super::block` on AVX-512F.
///
/// # Safety
/// As `super::block`'s, with AVX-512F available.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn block(job: Job) {
    super::run(Avx512(()), job)
}

/// The deinterleaving picks of `load_tile`, the interleaving picks of `store`, and a tile's x,
/// y and z rows of each frame.
type Scratch = ([[__m512i; 2]; 3], ([__m512i; 3], [__m512i; 3]), [Rows; 3]);

// SAFETY (every block below): an `Avx512` is made only inside `block`, which runs where the
// processor has AVX-512F, so holding one proves the features (inlining into `block` is for speed).
impl Isa for Avx512 {
    type R = __m512;
    type Scratch = Scratch;
    #[inline(always)]
    fn scratch(self) -> Scratch {
        let rows = || Rows([[0.0; LANES]; TILE16]);
        // SAFETY: see the impl.
        unsafe {
            (
                deinterleave_indices(),
                interleave_indices(),
                [rows(), rows(), rows()],
            )
        }
    }
    #[inline(always)]
    fn zero(self) -> __m512 {
        // SAFETY: see the impl.
        unsafe { _mm512_setzero_ps() }
    }
    #[inline(always)]
    fn splat(self, x: f32) -> __m512 {
        // SAFETY: see the impl.
        unsafe { _mm512_set1_ps(x) }
    }
    #[inline(always)]
    fn add(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see the impl.
        unsafe { _mm512_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see the impl.
        unsafe { _mm512_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see the impl.
        unsafe { _mm512_mul_ps(a, b) }
    }
    #[inline(always)]
    fn sqrt(self, a: __m512) -> __m512 {
        // SAFETY: see the impl.
        unsafe { _mm512_sqrt_ps(a) }
    }
    #[inline(always)]
    fn div_where_positive(self, x: __m512, len: __m512) -> __m512 {
        // SAFETY: see the impl.
        unsafe {
            let some = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(len, _mm512_setzero_ps());
            _mm512_mask_div_ps(x, some, x, len)
        }
    }
    #[inline(always)]
    fn store_row(self, rows: &mut Rows, i: usize, r: __m512) {
        // SAFETY: see the impl; a row of `Rows` is 16 floats at a 64-byte boundary.
        unsafe { _mm512_store_ps(rows.0[i].as_mut_ptr(), r) }
    }
    #[inline(always)]
    fn transpose(self, rows: &Rows) -> [__m512; 16] {
        // SAFETY: see the impl.
        unsafe { transpose(rows) }
    }
    /// `Isa::load_tile`: each frame's row of the tile read as three vectors (masked past the mesh's
    /// last vertex), split into x, y and z, then the tile transposed.
    #[target_feature(enable = "avx512f")]
    unsafe fn load_tile(self, at: TileAt, scratch: &mut Scratch, into: &mut [[__m512; 3]]) {
        let TileAt { frames, v, u0 } = at;
        let (picks, _, rows) = scratch;
        let floats = 3 * (v - u0).min(TILE16);
        let masks: [__mmask16; 3] = [0, 1, 2].map(|j| {
            let left = floats.saturating_sub(16 * j).min(16);
            ((1u32 << left) - 1) as __mmask16
        });
        for (f, frame) in frames.chunks_exact(v).enumerate() {
            let row = frame[u0..].as_ptr().cast::<f32>();
            // SAFETY: the masks cover only the frame's floats from vertex u0 on (an address past
            // them is formed by wrapping arithmetic and never read).
            let r: [__m512; 3] = [0, 1, 2]
                .map(|j| unsafe { _mm512_maskz_loadu_ps(masks[j], row.wrapping_add(16 * j)) });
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
    /// The tile's rows into each live frame's slices from vertex `at` of the block: xyz and xyz1,
    /// full vector stores for a whole tile, float by float for the block's last few vertices.
    #[target_feature(enable = "avx512f")]
    unsafe fn store(self, tile: &Tile, scratch: &Scratch, group: &mut [FrameOfBlock], at: usize) {
        let (pick_xy, pick_z) = &scratch.1;
        let [nx, ny, nz, tx, ty, tz] = super::by_frame(self, tile);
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
                    unsafe {
                        _mm512_storeu_ps(ns.as_mut_ptr().cast::<f32>().add(16 * j), normal[j])
                    };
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
    #[inline(always)]
    fn buffers(self) -> &'static LocalKey<RefCell<Buffers<__m512>>> {
        &BUFFERS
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
