//! CPU reference for the displacement pass (same math as shaders/displace.wgsl).

use super::Influences;

/// p_v = base_v + amp · Σ_k w_vk · Δm_k for one frame; `deltas` holds one displacement per marker.
pub fn displace(
    base: &[[f32; 3]],
    influences: &Influences,
    deltas: &[[f32; 3]],
    amplify: f32,
    out: &mut [[f32; 3]],
) {
    let k = influences.k;
    for (v, (p, o)) in base.iter().zip(out.iter_mut()).enumerate() {
        let mut d = [0.0f32; 3];
        for s in v * k..(v + 1) * k {
            let w = influences.weights[s];
            let m = deltas[influences.markers[s] as usize];
            for a in 0..3 {
                d[a] += w * m[a];
            }
        }
        *o = [
            p[0] + amplify * d[0],
            p[1] + amplify * d[1],
            p[2] + amplify * d[2],
        ];
    }
}
