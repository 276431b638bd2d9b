//! The AVX-512 form of `cpu::Job::run` for whole tiles of 16 vertices. The portable loop keeps
//! the sixteen frames of a vertex in lanes and then spends most of its time scattering them to
//! sixteen output rows one float at a time; here a tile's sixteen vertices × sixteen frames are
//! transposed in registers and interleaved to xyz, so each frame's row of the tile leaves as
//! three full vector stores. Written with intrinsics because no library offers this kernel and
//! the compiler does not find the transpose.

use super::cpu::{Block, Job, LANES};
use std::arch::x86_64::*;

/// Vertices per tile: one per lane.
pub const TILE16: usize = 16;

/// Whether the running processor can take this path: AVX-512F, and the AVX2 and FMA its
/// callers run the remainder with (every AVX-512 processor has them, but a hypervisor may
/// hide features one by one).
pub fn available() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx2")
        && is_x86_feature_detected!("fma")
}

/// Sixteen vertices' rows of sixteen frames, one 64-byte line each.
#[repr(align(64))]
pub(super) struct Rows(pub(super) [[f32; LANES]; TILE16]);

/// Deforms vertices `v0..v0 + 16` for every frame of `b` into `rows` (row f at `f * stride`,
/// vertex v at `3 * (v - at)`), exactly as `Job::run` does.
///
/// # Safety
/// AVX-512F is available; the tile's influence slots exist and each names a marker of `b`; the
/// rows are long enough for the tile.
#[target_feature(enable = "avx512f")]
pub unsafe fn tile(job: &Job, b: &Block, v0: usize, at: usize, stride: usize, rows: &mut [f32]) {
    const _: () = assert!(LANES == 16, "one zmm register holds a block's frames");
    let k = job.k;
    let (weights, markers) = (&job.influences.weights, &job.influences.markers);
    let amp = _mm512_set1_ps(job.amplify);
    let (mut xs, mut ys, mut zs) = (
        Rows([[0.0; LANES]; TILE16]),
        Rows([[0.0; LANES]; TILE16]),
        Rows([[0.0; LANES]; TILE16]),
    );
    debug_assert!((v0 + TILE16) * k <= weights.len().min(markers.len()));
    debug_assert!(b.frames == 0 || (b.frames - 1) * stride + 3 * (v0 + TILE16 - at) <= rows.len());
    // SAFETY: reads the 16 floats of a 16-float array.
    let load = |a: &[f32; LANES]| unsafe { _mm512_loadu_ps(a.as_ptr()) };
    for i in 0..TILE16 {
        let v = v0 + i;
        let (mut ax, mut ay, mut az) = (
            _mm512_setzero_ps(),
            _mm512_setzero_ps(),
            _mm512_setzero_ps(),
        );
        for s in v * k..(v + 1) * k {
            // SAFETY: slot s of the tile exists and names a marker of `b` (the caller checked
            // both), whose deltas are LANES floats from m in each of dx, dy and dz.
            let (w, x, y, z) = unsafe {
                let m = *markers.get_unchecked(s) as usize * LANES;
                (
                    _mm512_set1_ps(*weights.get_unchecked(s)),
                    _mm512_loadu_ps(b.dx.as_ptr().add(m)),
                    _mm512_loadu_ps(b.dy.as_ptr().add(m)),
                    _mm512_loadu_ps(b.dz.as_ptr().add(m)),
                )
            };
            ax = _mm512_fmadd_ps(w, x, ax);
            ay = _mm512_fmadd_ps(w, y, ay);
            az = _mm512_fmadd_ps(w, z, az);
        }
        let p = job.base[v];
        ax = _mm512_fmadd_ps(amp, ax, _mm512_set1_ps(p[0]));
        ay = _mm512_fmadd_ps(amp, ay, _mm512_set1_ps(p[1]));
        az = _mm512_fmadd_ps(amp, az, _mm512_set1_ps(p[2]));
        if job.head_motion {
            let h = _mm512_set1_ps(job.heads[v]);
            let r = |j: usize| load(&b.r[j]);
            let row = |j: usize, t: &[f32; LANES]| {
                let m = _mm512_fmadd_ps(r(3 * j + 2), az, load(t));
                let m = _mm512_fmadd_ps(r(3 * j + 1), ay, m);
                _mm512_fmadd_ps(r(3 * j), ax, m)
            };
            let (mx, my, mz) = (row(0, &b.t[0]), row(1, &b.t[1]), row(2, &b.t[2]));
            ax = _mm512_fmadd_ps(h, _mm512_sub_ps(mx, ax), ax);
            ay = _mm512_fmadd_ps(h, _mm512_sub_ps(my, ay), ay);
            az = _mm512_fmadd_ps(h, _mm512_sub_ps(mz, az), az);
        }
        // SAFETY: each row of `Rows` is 16 floats at a 64-byte boundary.
        unsafe {
            _mm512_store_ps(xs.0[i].as_mut_ptr(), ax);
            _mm512_store_ps(ys.0[i].as_mut_ptr(), ay);
            _mm512_store_ps(zs.0[i].as_mut_ptr(), az);
        }
    }
    let (cx, cy, cz) = (transpose(&xs), transpose(&ys), transpose(&zs));
    let (pick_xy, pick_z) = interleave_indices();
    for f in 0..b.frames {
        let start = f * stride + 3 * (v0 - at);
        for (j, (ixy, iz)) in pick_xy.iter().zip(&pick_z).enumerate() {
            let xy = _mm512_permutex2var_ps(cx[f], *ixy, cy[f]);
            let xyz = _mm512_permutex2var_ps(xy, *iz, cz[f]);
            // SAFETY: the caller's rows hold the tile's 48 floats of frame f from `start`.
            unsafe { _mm512_storeu_ps(rows.as_mut_ptr().add(start + 16 * j), xyz) };
        }
    }
}

/// Column f of `m` (frame f of the tile's sixteen vertices) as register f: unpack pairs,
/// shuffle quads inside 128-bit lanes, then exchange lanes twice.
#[target_feature(enable = "avx512f")]
pub(super) fn transpose(m: &Rows) -> [__m512; 16] {
    // SAFETY: each row of `Rows` is 16 floats at a 64-byte boundary.
    let r: [__m512; 16] = std::array::from_fn(|i| unsafe { _mm512_load_ps(m.0[i].as_ptr()) });
    let mut t = [_mm512_setzero_ps(); 16];
    for i in 0..8 {
        t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
        t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
    }
    // s[4g + c], lane L: column 4L + c of vertices 4g..4g+3.
    let mut s = [_mm512_setzero_ps(); 16];
    for g in 0..4 {
        let (a, b) = (4 * g, 4 * g + 2);
        s[4 * g] = _mm512_shuffle_ps::<0x44>(t[a], t[b]);
        s[4 * g + 1] = _mm512_shuffle_ps::<0xEE>(t[a], t[b]);
        s[4 * g + 2] = _mm512_shuffle_ps::<0x44>(t[a + 1], t[b + 1]);
        s[4 * g + 3] = _mm512_shuffle_ps::<0xEE>(t[a + 1], t[b + 1]);
    }
    let mut out = [_mm512_setzero_ps(); 16];
    for c in 0..4 {
        let (a, b, cc, d) = (s[c], s[4 + c], s[8 + c], s[12 + c]);
        let u0 = _mm512_shuffle_f32x4::<0x44>(a, b);
        let u1 = _mm512_shuffle_f32x4::<0xEE>(a, b);
        let u2 = _mm512_shuffle_f32x4::<0x44>(cc, d);
        let u3 = _mm512_shuffle_f32x4::<0xEE>(cc, d);
        out[c] = _mm512_shuffle_f32x4::<0x88>(u0, u2);
        out[4 + c] = _mm512_shuffle_f32x4::<0xDD>(u0, u2);
        out[8 + c] = _mm512_shuffle_f32x4::<0x88>(u1, u3);
        out[12 + c] = _mm512_shuffle_f32x4::<0xDD>(u1, u3);
    }
    out
}

/// Permutation indices that turn sixteen x, y and z into 48 floats x0 y0 z0 x1 …: first x and
/// y into place (z lanes left for later), then z.
#[target_feature(enable = "avx512f")]
pub(super) fn interleave_indices() -> ([__m512i; 3], [__m512i; 3]) {
    let mut xy = [[0i32; 16]; 3];
    let mut z = [[0i32; 16]; 3];
    for j in 0..3 {
        for l in 0..16 {
            let e = 16 * j + l;
            let (v, c) = ((e / 3) as i32, e % 3);
            xy[j][l] = match c {
                0 => v,
                1 => 16 + v,
                _ => 0,
            };
            z[j][l] = if c == 2 { 16 + v } else { l as i32 };
        }
    }
    // SAFETY: reads the 64 bytes of a 16-integer array.
    let load = |a: &[i32; 16]| unsafe { _mm512_loadu_si512(a.as_ptr().cast()) };
    (
        [load(&xy[0]), load(&xy[1]), load(&xy[2])],
        [load(&z[0]), load(&z[1]), load(&z[2])],
    )
}
