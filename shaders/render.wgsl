// Stimulus rendering: the deformed mesh drawn straight from the deformation engine's buffers
// (positions, normals, tangents per frame) with the frame's wrinkle map (thesis §8.6) as a
// tangent-space normal map, a skin albedo lit by a three-point rig (Lambert diffuse plus
// Blinn-Phong specular). The target is sRGB, so the colour written here is linear.

struct Scene {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    key: vec4<f32>,
    fill: vec4<f32>,
    rim: vec4<f32>,
    albedo: vec4<f32>,
}

@group(0) @binding(0) var<uniform> scene: Scene;
@group(0) @binding(1) var wrinkle_map: texture_2d<f32>;
@group(0) @binding(2) var wrinkle_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = scene.view_proj * vec4<f32>(v.position, 1.0);
    out.world = v.position;
    out.normal = v.normal;
    out.tangent = v.tangent;
    out.uv = v.uv;
    return out;
}

// The map's bytes decode as (b - 128) / 127, as src/wrinkle/normal_map.rs writes them.
fn mapped_normal(n: vec3<f32>, tangent: vec4<f32>, uv: vec2<f32>) -> vec3<f32> {
    let m = (textureSample(wrinkle_map, wrinkle_sampler, uv).xyz * 255.0 - 128.0) / 127.0;
    let t0 = tangent.xyz - n * dot(n, tangent.xyz);
    let tl = length(t0);
    if (tl < 1e-8) {
        return n;
    }
    let t = t0 / tl;
    // glTF: bitangent = cross(normal, tangent) * w.
    let b = cross(n, t) * tangent.w;
    return normalize(t * m.x + b * m.y + n * max(m.z, 0.0));
}

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var n = normalize(in.normal);
    let to_eye = normalize(scene.eye.xyz - in.world);
    if (!front || dot(n, to_eye) < 0.0) {
        n = -n; // the inside of the mouth, or a lid seen from behind
    }
    n = mapped_normal(n, in.tangent, in.uv);
    let key = scene.key.xyz;
    let diffuse = 0.95 * max(dot(n, key), 0.0)
        + 0.35 * max(dot(n, scene.fill.xyz), 0.0)
        + 0.30 * pow(1.0 - max(dot(n, to_eye), 0.0), 2.0) * max(dot(n, scene.rim.xyz), 0.0)
        + 0.10;
    let h = normalize(key + to_eye);
    let specular = 0.16 * pow(max(dot(n, h), 0.0), 32.0);
    return vec4<f32>(scene.albedo.xyz * diffuse + vec3<f32>(specular), 1.0);
}
