//! Pictures for looking at what a stage did: a small CPU rasterizer for meshes (shaded, with a
//! triangle-id buffer for picking vertices) and labelled points. The wgpu stimulus renderer is
//! a separate stage; this one needs no GPU so every stage can draw in tests and on CI.

mod canvas;
mod markers;
mod raster;
mod trajectory;
mod weights;

pub use canvas::Canvas;
pub use markers::{
    draw_correspondence, draw_points_on_mesh, draw_take_frame, draw_vertex_grid, region_colour,
    SurfacePoint,
};
pub use raster::{crop, crop_around, MeshPicture, View};
pub use trajectory::{draw_trajectories, Series};
pub use weights::{
    contact_sheet, draw_uv_weight_map, draw_weight_map, sheet_indices, weight_colour,
};
