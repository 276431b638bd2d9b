// The per-frame deformation (thesis §8.4–8.6) for a batch of frames, one invocation per
// (vertex or triangle or wrinkle pair, frame):
//   positions:    p = base + amp * sum_k w_k * dm_k(f), then the rigid head pose of the frame
//                 about the pivot, blended by the vertex's head weight (1 on the head, 0 on the
//                 shoulders);
//   face_normals: area-weighted normal and UV tangent of each deformed triangle;
//   vertex_normals: a gather over each vertex's triangles (CSR, welded across UV seams), so no
//                 float atomics are needed;
//   compression:  eq. 8.33, p = clamp(s * |d0 - df| / d0, 0, 1) per wrinkle pair.
// Vertices are laid out 2D across workgroups (x fastest) so a mesh may need more than
// 65 535 workgroups in one row; frames run along z. A large mesh runs as parts (see
// src/deform/partition.rs): vertex and triangle indices here are the part's own, its owned
// vertices first, then the halo its triangles reach.

struct Params {
    vertex_count: u32,
    triangle_count: u32,
    influences: u32,      // K slots per vertex
    marker_count: u32,
    frames: u32,          // frames in this batch
    row: u32,             // invocations per row of the 2D layout (workgroups in x * 64)
    amplify: f32,
    head_motion: u32,     // 0: skip the head pose
    pivot: vec3<f32>,
    pair_count: u32,
    compression_scale: f32,
    owned_count: u32,     // vertices this part writes normals for (the rest are its halo)
    _pad1: u32,
    _pad2: u32,
}

struct HeadPose {
    rotation: vec4<f32>,     // unit quaternion (x, y, z, w)
    translation: vec4<f32>,  // xyz; w unused
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> base_positions: array<f32>;      // 3 per vertex
@group(0) @binding(2) var<storage, read> influence_markers: array<u32>;   // K per vertex
@group(0) @binding(3) var<storage, read> influence_weights: array<f32>;   // K per vertex
@group(0) @binding(4) var<storage, read> head_weights: array<f32>;        // 1 per vertex
@group(0) @binding(5) var<storage, read> marker_deltas: array<f32>;       // 3 per marker per frame
@group(0) @binding(6) var<storage, read> head_poses: array<HeadPose>;     // 1 per frame
@group(0) @binding(7) var<storage, read_write> out_positions: array<f32>; // 3 per vertex per frame

@group(1) @binding(0) var<storage, read> triangles: array<u32>;           // 3 per triangle
@group(1) @binding(1) var<storage, read> uvs: array<f32>;                 // 2 per vertex (or 2 zeros)
@group(1) @binding(2) var<storage, read> vertex_triangle_offsets: array<u32>;
@group(1) @binding(3) var<storage, read> vertex_triangles: array<u32>;
@group(1) @binding(4) var<storage, read_write> face_normals_out: array<f32>;  // 3 per triangle per frame
@group(1) @binding(7) var<storage, read_write> face_tangents: array<f32>;     // 3 per triangle per frame
@group(1) @binding(5) var<storage, read_write> out_normals: array<f32>;   // 3 per vertex per frame
@group(1) @binding(6) var<storage, read_write> out_tangents: array<f32>;  // 4 per vertex per frame

fn index(gid: vec3<u32>) -> u32 {
    return gid.x + gid.y * params.row;
}

fn rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

fn base(v: u32) -> vec3<f32> {
    return vec3<f32>(base_positions[3u * v], base_positions[3u * v + 1u], base_positions[3u * v + 2u]);
}

fn delta(i: u32) -> vec3<f32> {
    return vec3<f32>(marker_deltas[3u * i], marker_deltas[3u * i + 1u], marker_deltas[3u * i + 2u]);
}

fn deformed(f: u32, v: u32) -> vec3<f32> {
    let o = 3u * (f * params.vertex_count + v);
    return vec3<f32>(out_positions[o], out_positions[o + 1u], out_positions[o + 2u]);
}

@compute @workgroup_size(64)
fn positions(@builtin(global_invocation_id) gid: vec3<u32>) {
    let v = index(gid);
    let f = gid.z;
    if (v >= params.vertex_count || f >= params.frames) {
        return;
    }
    var d = vec3<f32>(0.0);
    let first = v * params.influences;
    let deltas = f * params.marker_count;
    for (var k = 0u; k < params.influences; k++) {
        let w = influence_weights[first + k];
        d += w * delta(deltas + influence_markers[first + k]);
    }
    var p = base(v) + params.amplify * d;
    if (params.head_motion != 0u) {
        let pose = head_poses[f];
        let moved = rotate(pose.rotation, p - params.pivot) + params.pivot + pose.translation.xyz;
        p = mix(p, moved, head_weights[v]);
    }
    let o = 3u * (f * params.vertex_count + v);
    out_positions[o] = p.x;
    out_positions[o + 1u] = p.y;
    out_positions[o + 2u] = p.z;
}

@compute @workgroup_size(64)
fn face_normals(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = index(gid);
    let f = gid.z;
    if (t >= params.triangle_count || f >= params.frames) {
        return;
    }
    let i = vec3<u32>(triangles[3u * t], triangles[3u * t + 1u], triangles[3u * t + 2u]);
    let a = deformed(f, i.x);
    let e1 = deformed(f, i.y) - a;
    let e2 = deformed(f, i.z) - a;
    // |n| = twice the area: larger triangles weigh more in the vertex sum.
    let n = cross(e1, e2);
    let uv0 = vec2<f32>(uvs[2u * i.x], uvs[2u * i.x + 1u]);
    let d1 = vec2<f32>(uvs[2u * i.y], uvs[2u * i.y + 1u]) - uv0;
    let d2 = vec2<f32>(uvs[2u * i.z], uvs[2u * i.z + 1u]) - uv0;
    let det = d1.x * d2.y - d2.x * d1.y;
    var tangent = vec3<f32>(0.0);
    if (abs(det) > 1e-20) {
        // Area-weighted like n: (d2.y e1 - d1.y e2) / det scaled by |det|.
        tangent = (d2.y * e1 - d1.y * e2) * sign(det);
    }
    // Normals and tangents in two buffers: half the largest binding of one buffer of both.
    let o = 3u * (f * params.triangle_count + t);
    face_normals_out[o] = n.x;
    face_normals_out[o + 1u] = n.y;
    face_normals_out[o + 2u] = n.z;
    face_tangents[o] = tangent.x;
    face_tangents[o + 1u] = tangent.y;
    face_tangents[o + 2u] = tangent.z;
}

@compute @workgroup_size(64)
fn vertex_normals(@builtin(global_invocation_id) gid: vec3<u32>) {
    let v = index(gid);
    let f = gid.z;
    if (v >= params.owned_count || f >= params.frames) {
        return;
    }
    var n = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    var handed = 0.0;
    for (var j = vertex_triangle_offsets[v]; j < vertex_triangle_offsets[v + 1u]; j++) {
        let o = 3u * (f * params.triangle_count + vertex_triangles[j]);
        n += vec3<f32>(face_normals_out[o], face_normals_out[o + 1u], face_normals_out[o + 2u]);
        t += vec3<f32>(face_tangents[o], face_tangents[o + 1u], face_tangents[o + 2u]);
    }
    let len = length(n);
    if (len > 0.0) {
        n = n / len;
    }
    // Gram-Schmidt against the normal; w = +1 (tangent space right-handed) by convention.
    t = t - n * dot(n, t);
    let tl = length(t);
    if (tl > 0.0) {
        t = t / tl;
    }
    let o = 3u * (f * params.vertex_count + v);
    out_normals[o] = n.x;
    out_normals[o + 1u] = n.y;
    out_normals[o + 2u] = n.z;
    let q = 4u * (f * params.vertex_count + v);
    out_tangents[q] = t.x;
    out_tangents[q + 1u] = t.y;
    out_tangents[q + 2u] = t.z;
    out_tangents[q + 3u] = 1.0;
}

// Wrinkle pairs: marker indices and rest distance d0 per pair; marker rest positions.
@group(2) @binding(0) var<storage, read> pairs: array<vec4<f32>>;         // (a, b, d0, unused)
@group(2) @binding(1) var<storage, read> marker_rest: array<f32>;         // 3 per marker
@group(2) @binding(2) var<storage, read_write> compression_rates: array<f32>; // pairs per frame

fn rest(m: u32) -> vec3<f32> {
    return vec3<f32>(marker_rest[3u * m], marker_rest[3u * m + 1u], marker_rest[3u * m + 2u]);
}

@compute @workgroup_size(64)
fn compression(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = gid.x;
    let f = gid.z;
    if (p >= params.pair_count || f >= params.frames) {
        return;
    }
    let pair = pairs[p];
    let a = u32(pair.x);
    let b = u32(pair.y);
    let deltas = f * params.marker_count;
    let pa = rest(a) + params.amplify * delta(deltas + a);
    let pb = rest(b) + params.amplify * delta(deltas + b);
    let d0 = pair.z;
    var rate = 0.0;
    if (d0 > 0.0) {
        rate = clamp(params.compression_scale * abs(d0 - distance(pa, pb)) / d0, 0.0, 1.0);
    }
    compression_rates[f * params.pair_count + p] = rate;
}
