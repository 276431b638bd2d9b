//! The sixteen frames of `Isa` in two AVX2 registers (frames 0–7, then 8–15), for processors
//! without AVX-512: each frame's row of a tile is read as six vectors, split into x, y and z by
//! blends and one permutation each, and a tile's 16 × 16 floats are transposed as four 8 × 8
//! blocks; the results leave the same way backwards.

use super::{Buffers, FrameOfBlock, Isa, Job, Tile, TileAt};
use crate::deform::avx512::{Rows, TILE16};
use crate::deform::cpu::LANES;
use std::arch::x86_64::*;
use std::cell::RefCell;
use std::thread::LocalKey;

/// Sixteen floats, one per frame: frames 0–7, then 8–15.
type R = [__m256; 2];

std::thread_local! {
    /// A lane block's tiles' vertices and faces in lanes, reused by each worker thread.
    static BUFFERS: RefCell<Buffers<R>> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Proof that the processor has AVX2: made only inside `block`, whose caller checked.
#[derive(Clone, Copy)]
struct Avx2(());

/// `super::block` on AVX2.
///
/// # Safety
/// As `super::block`'s, with AVX2 available.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn block(job: Job) {
    super::run(Avx2(()), job)
}

/// Component d of vertex l is float 3l + d of a tile's half: vector (3l + d) / 8, lane
/// (3l + d) mod 8, so each component's eight lanes are disjoint across the three vectors and a
/// blend of them holds all eight (`split`'s masks); `ORDER[d]` puts them in order
/// (`permutevar8x32`: lane l takes lane `ORDER[d][l]`) and its inverse `SCATTER[d]` back.
const ORDER: [[i32; 8]; 3] = [
    [0, 3, 6, 1, 4, 7, 2, 5],
    [1, 4, 7, 2, 5, 0, 3, 6],
    [2, 5, 0, 3, 6, 1, 4, 7],
];
const SCATTER: [[i32; 8]; 3] = [
    [0, 3, 6, 1, 4, 7, 2, 5],
    [5, 0, 3, 6, 1, 4, 7, 2],
    [2, 5, 0, 3, 6, 1, 4, 7],
];

/// `ORDER` and `SCATTER` as vectors, and a tile's x, y and z rows of each frame.
type Scratch = ([__m256i; 3], [__m256i; 3], [Rows; 3]);

// SAFETY (every block below): an `Avx2` is made only inside `block`, which runs where the
// processor has AVX2, so holding one proves the features (inlining into `block` is for speed).
impl Isa for Avx2 {
    type R = R;
    type Scratch = Scratch;
    #[inline(always)]
    fn scratch(self) -> Scratch {
        // SAFETY: see the impl; each load reads the 32 bytes of an 8-integer array.
        let load = |a: &[i32; 8]| unsafe { _mm256_loadu_si256(a.as_ptr().cast()) };
        let rows = || Rows([[0.0; LANES]; TILE16]);
        (
            [load(&ORDER[0]), load(&ORDER[1]), load(&ORDER[2])],
            [load(&SCATTER[0]), load(&SCATTER[1]), load(&SCATTER[2])],
            [rows(), rows(), rows()],
        )
    }
    #[inline(always)]
    fn zero(self) -> R {
        // SAFETY: see the impl.
        unsafe { [_mm256_setzero_ps(); 2] }
    }
    #[inline(always)]
    fn splat(self, x: f32) -> R {
        // SAFETY: see the impl.
        unsafe { [_mm256_set1_ps(x); 2] }
    }
    #[inline(always)]
    fn add(self, a: R, b: R) -> R {
        // SAFETY: see the impl.
        unsafe { [_mm256_add_ps(a[0], b[0]), _mm256_add_ps(a[1], b[1])] }
    }
    #[inline(always)]
    fn sub(self, a: R, b: R) -> R {
        // SAFETY: see the impl.
        unsafe { [_mm256_sub_ps(a[0], b[0]), _mm256_sub_ps(a[1], b[1])] }
    }
    #[inline(always)]
    fn mul(self, a: R, b: R) -> R {
        // SAFETY: see the impl.
        unsafe { [_mm256_mul_ps(a[0], b[0]), _mm256_mul_ps(a[1], b[1])] }
    }
    #[inline(always)]
    fn sqrt(self, a: R) -> R {
        // SAFETY: see the impl.
        unsafe { [_mm256_sqrt_ps(a[0]), _mm256_sqrt_ps(a[1])] }
    }
    #[inline(always)]
    fn div_where_positive(self, x: R, len: R) -> R {
        // The quotient is computed in every lane and kept where len > 0, as AVX-512's masked
        // division keeps it.
        // SAFETY: see the impl.
        unsafe {
            let zero = _mm256_setzero_ps();
            let some = [
                _mm256_cmp_ps::<_CMP_GT_OQ>(len[0], zero),
                _mm256_cmp_ps::<_CMP_GT_OQ>(len[1], zero),
            ];
            [
                _mm256_blendv_ps(x[0], _mm256_div_ps(x[0], len[0]), some[0]),
                _mm256_blendv_ps(x[1], _mm256_div_ps(x[1], len[1]), some[1]),
            ]
        }
    }
    #[inline(always)]
    fn store_row(self, rows: &mut Rows, i: usize, r: R) {
        let row = &mut rows.0[i];
        // SAFETY: see the impl; a row of `Rows` is 16 floats at a 64-byte boundary.
        unsafe {
            _mm256_store_ps(row.as_mut_ptr(), r[0]);
            _mm256_store_ps(row.as_mut_ptr().add(8), r[1]);
        }
    }
    #[inline(always)]
    fn transpose(self, rows: &Rows) -> [R; 16] {
        // SAFETY: see the impl.
        unsafe { transpose(rows) }
    }
    /// `Isa::load_tile`: each frame's 48 floats of the tile (zeros past the mesh's last vertex)
    /// split into x, y and z rows, then each row transposed to the vertices' sixteen frames.
    #[target_feature(enable = "avx2")]
    unsafe fn load_tile(self, at: TileAt, scratch: &mut Scratch, into: &mut [[R; 3]]) {
        let TileAt { frames, v, u0 } = at;
        let (order, _, rows) = scratch;
        let count = (v - u0).min(TILE16);
        let mut short = [0.0f32; 48];
        for (f, frame) in frames.chunks_exact(v).enumerate() {
            let tile = frame[u0..u0 + count].as_flattened();
            let floats: &[f32] = if count == TILE16 {
                tile
            } else {
                short[..tile.len()].copy_from_slice(tile);
                &short
            };
            for half in 0..2 {
                let at = floats[24 * half..].as_ptr();
                // SAFETY: `floats` holds 48 floats, 24 of them from `at`.
                let a: [__m256; 3] = unsafe {
                    [
                        _mm256_loadu_ps(at),
                        _mm256_loadu_ps(at.add(8)),
                        _mm256_loadu_ps(at.add(16)),
                    ]
                };
                for (d, row) in rows.iter_mut().enumerate() {
                    let c = split(a, d, order[d]);
                    // SAFETY: each row of `Rows` is 16 floats at a 64-byte boundary.
                    unsafe { _mm256_store_ps(row.0[f].as_mut_ptr().add(8 * half), c) };
                }
            }
        }
        // Straight into the vertices' lanes: vertex c's frames are column c of each row set.
        for (d, row) in rows.iter().enumerate() {
            for (frames, vertices) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                for (k, column) in block8(row, frames, vertices).into_iter().enumerate() {
                    into[8 * vertices + k][d][frames] = column;
                }
            }
        }
    }
    /// `Isa::store`: the tile's rows transposed to frames, each frame's eight-vertex halves joined
    /// to xyz and xyz1, stored whole for a whole tile, through a buffer for a short one.
    #[target_feature(enable = "avx2")]
    unsafe fn store(self, tile: &Tile, scratch: &Scratch, group: &mut [FrameOfBlock], at: usize) {
        let scatter = &scratch.1;
        let [nx, ny, nz, tx, ty, tz] = super::by_frame(self, tile);
        let one = _mm256_set1_ps(1.0);
        let (mut n_short, mut t_short) = ([0.0f32; 48], [0.0f32; 64]);
        for (f, (_, ns, ts)) in group.iter_mut().enumerate() {
            let len = (ns.len() - at).min(TILE16);
            let whole = len == TILE16;
            let (n_out, t_out): (&mut [f32], &mut [f32]) = if whole {
                (
                    ns[at..at + TILE16].as_flattened_mut(),
                    ts[at..at + TILE16].as_flattened_mut(),
                )
            } else {
                (&mut n_short, &mut t_short)
            };
            for half in 0..2 {
                let normal = join([nx[f][half], ny[f][half], nz[f][half]], scatter);
                let tangent = join4([tx[f][half], ty[f][half], tz[f][half], one]);
                for (j, r) in normal.iter().enumerate() {
                    // SAFETY: `n_out` holds the 16 normals' 48 floats.
                    unsafe { _mm256_storeu_ps(n_out.as_mut_ptr().add(24 * half + 8 * j), *r) };
                }
                for (j, r) in tangent.iter().enumerate() {
                    // SAFETY: `t_out` holds the 16 tangents' 64 floats.
                    unsafe { _mm256_storeu_ps(t_out.as_mut_ptr().add(32 * half + 8 * j), *r) };
                }
            }
            if !whole {
                ns[at..at + len]
                    .as_flattened_mut()
                    .copy_from_slice(&n_short[..3 * len]);
                ts[at..at + len]
                    .as_flattened_mut()
                    .copy_from_slice(&t_short[..4 * len]);
            }
        }
    }
    #[inline(always)]
    fn buffers(self) -> &'static LocalKey<RefCell<Buffers<R>>> {
        &BUFFERS
    }
}

/// Component d of eight vertices out of their 24 floats x0 y0 z0 x1 … in `a`.
#[target_feature(enable = "avx2")]
fn split(a: [__m256; 3], d: usize, order: __m256i) -> __m256 {
    let mixed = match d {
        0 => _mm256_blend_ps::<0x24>(_mm256_blend_ps::<0x92>(a[0], a[1]), a[2]),
        1 => _mm256_blend_ps::<0x49>(_mm256_blend_ps::<0x24>(a[0], a[1]), a[2]),
        _ => _mm256_blend_ps::<0x92>(_mm256_blend_ps::<0x49>(a[0], a[1]), a[2]),
    };
    _mm256_permutevar8x32_ps(mixed, order)
}

/// Eight vertices' x, y and z into 24 floats x0 y0 z0 x1 …: each component scattered to the
/// lanes `split` takes it from, then the three vectors blended from them.
#[target_feature(enable = "avx2")]
fn join([x, y, z]: [__m256; 3], scatter: &[__m256i; 3]) -> [__m256; 3] {
    let (x, y, z) = (
        _mm256_permutevar8x32_ps(x, scatter[0]),
        _mm256_permutevar8x32_ps(y, scatter[1]),
        _mm256_permutevar8x32_ps(z, scatter[2]),
    );
    [
        _mm256_blend_ps::<0x24>(_mm256_blend_ps::<0x92>(x, y), z),
        _mm256_blend_ps::<0x49>(_mm256_blend_ps::<0x24>(x, y), z),
        _mm256_blend_ps::<0x92>(_mm256_blend_ps::<0x49>(x, y), z),
    ]
}

/// Eight x, y, z and w into 32 floats x0 y0 z0 w0 x1 …: two rounds of unpacking give each
/// 128-bit half one vertex (vertices r and r + 4 in register r), a lane exchange orders them.
#[target_feature(enable = "avx2")]
fn join4([x, y, z, w]: [__m256; 4]) -> [__m256; 4] {
    let (xz_lo, xz_hi) = (_mm256_unpacklo_ps(x, z), _mm256_unpackhi_ps(x, z));
    let (yw_lo, yw_hi) = (_mm256_unpacklo_ps(y, w), _mm256_unpackhi_ps(y, w));
    let r0 = _mm256_unpacklo_ps(xz_lo, yw_lo);
    let r1 = _mm256_unpackhi_ps(xz_lo, yw_lo);
    let r2 = _mm256_unpacklo_ps(xz_hi, yw_hi);
    let r3 = _mm256_unpackhi_ps(xz_hi, yw_hi);
    [
        _mm256_permute2f128_ps::<0x20>(r0, r1),
        _mm256_permute2f128_ps::<0x20>(r2, r3),
        _mm256_permute2f128_ps::<0x31>(r0, r1),
        _mm256_permute2f128_ps::<0x31>(r2, r3),
    ]
}

/// Column c of `m` (16 rows of 16) as value c: rows 0–7, then 8–15, each 8 × 8 block
/// transposed on its own (built whole, so nothing is zeroed first and copied over).
#[target_feature(enable = "avx2")]
fn transpose(m: &Rows) -> [R; 16] {
    let (a, b) = (block8(m, 0, 0), block8(m, 1, 0));
    let (c, d) = (block8(m, 0, 1), block8(m, 1, 1));
    std::array::from_fn(|col| {
        if col < 8 {
            [a[col], b[col]]
        } else {
            [c[col - 8], d[col - 8]]
        }
    })
}

/// The 8 × 8 block of `m` at rows 8·`rows`.., columns 8·`cols`.., transposed: column c of the
/// block as register c.
#[target_feature(enable = "avx2")]
fn block8(m: &Rows, rows: usize, cols: usize) -> [__m256; 8] {
    // SAFETY: each row of `Rows` is 16 floats at a 64-byte boundary, so both halves lie at
    // 32-byte boundaries.
    let r: [__m256; 8] = std::array::from_fn(|i| unsafe {
        _mm256_load_ps(m.0[8 * rows + i].as_ptr().add(8 * cols))
    });
    transpose8(r)
}

/// Column c of eight rows of eight as register c: unpack pairs, shuffle quads inside the
/// 128-bit halves, then exchange halves.
#[target_feature(enable = "avx2")]
fn transpose8(r: [__m256; 8]) -> [__m256; 8] {
    let mut t = [_mm256_setzero_ps(); 8];
    for i in 0..4 {
        t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
        t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
    }
    // s[c] (and s[4 + c], rows 4–7), half h: column c + 4h of rows 0–3.
    let mut s = [_mm256_setzero_ps(); 8];
    for g in 0..2 {
        let (a, b) = (4 * g, 4 * g + 2);
        s[4 * g] = _mm256_shuffle_ps::<0x44>(t[a], t[b]);
        s[4 * g + 1] = _mm256_shuffle_ps::<0xEE>(t[a], t[b]);
        s[4 * g + 2] = _mm256_shuffle_ps::<0x44>(t[a + 1], t[b + 1]);
        s[4 * g + 3] = _mm256_shuffle_ps::<0xEE>(t[a + 1], t[b + 1]);
    }
    let mut out = [_mm256_setzero_ps(); 8];
    for c in 0..4 {
        out[c] = _mm256_permute2f128_ps::<0x20>(s[c], s[4 + c]);
        out[4 + c] = _mm256_permute2f128_ps::<0x31>(s[c], s[4 + c]);
    }
    out
}
