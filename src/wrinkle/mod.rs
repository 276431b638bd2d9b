//! Wrinkles (thesis §8.6): marker compression (eq. 8.32–8.33) drives region normal maps,
//! blended into one map per frame in texture space, on the GPU (`gpu`) or the CPU (`blend`).
//! `layout` makes default region maps from the marker layout for meshes with UVs;
//! `normal_map` turns line drawings into maps, as the thesis' hand-drawn ones.

pub mod blend;
pub mod compression;
pub mod gpu;
pub mod layout;
pub mod normal_map;
pub mod picture;

pub use compression::{compression_track, CompressionMeter, CompressionOptions, CompressionTrack};
pub use layout::{default_region_maps, RegionMaps};
pub use normal_map::{LineOptions, NormalMap};
