//! Headless stimulus rendering: `camera` frames the face from its face frame and sets the light
//! rig; `gpu` draws the deformation engine's buffers in place with the frame's wrinkle map.
//! Without an adapter, stimuli are drawn by the CPU picture path (`wrinkle::picture`) instead.

pub mod camera;
pub mod gpu;

pub use camera::Framing;
pub use gpu::StimulusRenderer;
