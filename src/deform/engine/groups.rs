//! The engine's bind groups, built once with it: every buffer a pass reads or writes lives as
//! long as the engine, so no run creates one.

use super::{EnginePart, Params, Pipelines, Shared, PARAMS_STRIDE};

/// One part's bind groups: the positions pass, the face and the vertex normal passes.
pub(super) struct PartGroups {
    pub(super) positions: wgpu::BindGroup,
    pub(super) faces: [wgpu::BindGroup; 2],
    pub(super) vertices: [wgpu::BindGroup; 2],
}

/// The uniform block of part `part` at `offset` within it (0: vertex passes, 256: triangle
/// passes).
fn uniform(shared: &Shared, part: usize, offset: u64) -> wgpu::BindingResource<'_> {
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer: &shared.params,
        offset: part as u64 * PARAMS_STRIDE + offset,
        size: wgpu::BufferSize::new(std::mem::size_of::<Params>() as u64),
    })
}

/// A bind group of `pipeline`'s group `index` over `entries`.
fn group(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    index: u32,
    entries: &[(u32, wgpu::BindingResource)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = entries
        .iter()
        .map(|(binding, resource)| wgpu::BindGroupEntry {
            binding: *binding,
            resource: resource.clone(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(index),
        entries: &entries,
    })
}

/// Part `i`'s bind groups over its static and output buffers and the shared ones.
pub(super) fn part_groups(
    device: &wgpu::Device,
    p: &Pipelines,
    sh: &Shared,
    part: &EnginePart,
    i: usize,
) -> PartGroups {
    let (s, b) = (&part.statics, &part.buffers);
    PartGroups {
        positions: group(
            device,
            &p.positions,
            0,
            &[
                (0, uniform(sh, i, 0)),
                (1, s.base.as_entire_binding()),
                (2, s.influence_markers.as_entire_binding()),
                (3, s.influence_weights.as_entire_binding()),
                (4, s.head_weights.as_entire_binding()),
                (5, sh.deltas.as_entire_binding()),
                (6, sh.head.as_entire_binding()),
                (7, b.positions.as_entire_binding()),
            ],
        ),
        faces: [
            group(
                device,
                &p.face_normals,
                0,
                &[
                    (0, uniform(sh, i, 256)),
                    (7, b.positions.as_entire_binding()),
                ],
            ),
            group(
                device,
                &p.face_normals,
                1,
                &[
                    (0, s.triangles.as_entire_binding()),
                    (1, s.uvs.as_entire_binding()),
                    (4, b.face_normals.as_entire_binding()),
                    (7, b.face_tangents.as_entire_binding()),
                ],
            ),
        ],
        vertices: [
            group(device, &p.vertex_normals, 0, &[(0, uniform(sh, i, 0))]),
            group(
                device,
                &p.vertex_normals,
                1,
                &[
                    (2, s.gather_offsets.as_entire_binding()),
                    (3, s.gather.as_entire_binding()),
                    (4, b.face_normals.as_entire_binding()),
                    (5, b.normals.as_entire_binding()),
                    (6, b.tangents.as_entire_binding()),
                    (7, b.face_tangents.as_entire_binding()),
                ],
            ),
        ],
    }
}

/// The compression pass's groups 0 and 2 (uniforms of part 0 and the deltas; pairs, rests
/// and the rates).
pub(super) fn compression_groups(
    device: &wgpu::Device,
    p: &Pipelines,
    sh: &Shared,
) -> [wgpu::BindGroup; 2] {
    [
        group(
            device,
            &p.compression,
            0,
            &[(0, uniform(sh, 0, 0)), (5, sh.deltas.as_entire_binding())],
        ),
        group(
            device,
            &p.compression,
            2,
            &[
                (0, sh.pairs.as_entire_binding()),
                (1, sh.rest.as_entire_binding()),
                (2, sh.compression.as_entire_binding()),
            ],
        ),
    ]
}
