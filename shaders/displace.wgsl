// Marker displacement skinning for one frame (thesis eq. 8.25 with amplification, §8.7):
//   p_v = base_v + amp * sum_k w_vk * (m_k(f) - m_k(rest))
// Influences are sparse: K (marker index, weight) slots per vertex, weight 0 = unused slot.

struct Params {
    vertex_count: u32,
    influences: u32,   // K slots per vertex
    amplify: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> base_positions: array<f32>;     // 3 per vertex
@group(0) @binding(2) var<storage, read> influence_markers: array<u32>;  // K per vertex
@group(0) @binding(3) var<storage, read> influence_weights: array<f32>;  // K per vertex
@group(0) @binding(4) var<storage, read> marker_deltas: array<f32>;      // 3 per marker
@group(0) @binding(5) var<storage, read_write> out_positions: array<f32>; // 3 per vertex

@compute @workgroup_size(64)
fn displace(@builtin(global_invocation_id) gid: vec3<u32>) {
    let v = gid.x;
    if (v >= params.vertex_count) {
        return;
    }
    var d = vec3<f32>(0.0);
    let first = v * params.influences;
    for (var k = 0u; k < params.influences; k++) {
        let w = influence_weights[first + k];
        let m = influence_markers[first + k];
        d += w * vec3<f32>(marker_deltas[3u * m], marker_deltas[3u * m + 1u], marker_deltas[3u * m + 2u]);
    }
    let p = vec3<f32>(base_positions[3u * v], base_positions[3u * v + 1u], base_positions[3u * v + 2u]) + params.amplify * d;
    out_positions[3u * v] = p.x;
    out_positions[3u * v + 1u] = p.y;
    out_positions[3u * v + 2u] = p.z;
}
