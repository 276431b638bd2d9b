// The per-frame wrinkle map (thesis §8.6), one invocation per texel: region normal maps,
// weighted by their wrinkle pairs' compression p (eq. 8.33), blended over the base map as
// height slopes (n.xy / n.z). A texel that no weighted region touches keeps the base bytes, so
// all-zero weights give the base map exactly. Bytes decode as (b - 128) / 127 (128 is flat);
// src/wrinkle/blend.rs is the CPU reference, operation for operation.

struct BlendParams {
    width: u32,
    height: u32,
    regions: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: BlendParams;
@group(0) @binding(1) var base_map: texture_2d<f32>;
@group(0) @binding(2) var region_maps: texture_2d_array<f32>;
@group(0) @binding(3) var<storage, read> weights: array<f32>;
@group(0) @binding(4) var blended: texture_storage_2d<rgba8unorm, write>;

// The byte an rgba8unorm channel holds.
fn byte(c: f32) -> f32 {
    return round(c * 255.0);
}

fn decode(b: f32) -> f32 {
    return clamp((b - 128.0) / 127.0, -1.0, 1.0);
}

fn encode(c: f32) -> f32 {
    return clamp(round(c * 127.0 + 128.0), 0.0, 255.0);
}

fn slopes(t: vec4<f32>) -> vec2<f32> {
    let z = max(decode(byte(t.z)), 1.0 / 127.0);
    return vec2<f32>(decode(byte(t.x)) / z, decode(byte(t.y)) / z);
}

fn is_flat(t: vec4<f32>) -> bool {
    return byte(t.x) == 128.0 && byte(t.y) == 128.0 && byte(t.z) == 255.0;
}

@compute @workgroup_size(8, 8)
fn blend(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= params.width || gid.y >= params.height) {
        return;
    }
    let at = vec2<i32>(gid.xy);
    let base = textureLoad(base_map, at, 0);
    var s = slopes(base);
    var touched = false;
    for (var i = 0u; i < params.regions; i++) {
        let w = weights[i];
        if (w > 0.0) {
            let t = textureLoad(region_maps, at, i32(i), 0);
            if (!is_flat(t)) {
                s += w * slopes(t);
                touched = true;
            }
        }
    }
    if (!touched) {
        textureStore(blended, at, base);
        return;
    }
    let len = sqrt(s.x * s.x + s.y * s.y + 1.0);
    let n = vec3<f32>(s.x / len, s.y / len, 1.0 / len);
    textureStore(blended, at, vec4<f32>(encode(n.x), encode(n.y), encode(n.z), 255.0) / 255.0);
}
