//! Framing from the face frame: a perspective camera on the face's forward axis, looking at the
//! markers' centre with the face's up, far enough back that the markers' box (grown by a
//! margin) fills the picture; a three-point light rig fixed to the face (key from the viewer's
//! upper left raking across the forehead, fill from the right, rim from behind).

use crate::face_frame::FaceFrame;
use glam::{DVec3, Mat4, Vec3};

/// The uniform block of shaders/render.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SceneUniform {
    /// Clip-from-world matrix, column-major (`Framing::view_proj`).
    pub view_proj: [[f32; 4]; 4],
    /// Camera position in world space; w is 1.
    pub eye: [f32; 4],
    /// Unit vector towards the key light; w unused.
    pub key: [f32; 4],
    /// Unit vector towards the fill light; w unused.
    pub fill: [f32; 4],
    /// Unit vector towards the rim light; w unused.
    pub rim: [f32; 4],
    /// Linear skin albedo; w unused.
    pub albedo: [f32; 4],
}

/// A perspective camera on the face and its three-point light rig, in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Framing {
    /// Camera position, on the face's forward axis.
    pub eye: Vec3,
    /// Point the camera looks at: the centre of the markers' box.
    pub target: Vec3,
    /// Camera up: the face's up axis.
    pub up: Vec3,
    /// Vertical field of view, in radians.
    pub fov_y: f32,
    /// Picture width per unit of height.
    pub aspect: f32,
    /// Distance from the eye to the near clipping plane, in world units.
    pub near: f32,
    /// Distance from the eye to the far clipping plane, in world units.
    pub far: f32,
    /// Key light from the viewer's upper left: unit vector towards it.
    pub key: Vec3,
    /// Fill light from the viewer's right: unit vector towards it.
    pub fill: Vec3,
    /// Rim light from behind the face: unit vector towards it.
    pub rim: Vec3,
}

/// Skin albedo (linear).
pub const SKIN: [f32; 3] = [0.72, 0.50, 0.42];

impl Framing {
    /// Frames `points` (the markers at rest) seen from the front of `frame`, `margin` times
    /// their size, in a picture `aspect` wide per unit high.
    pub fn face(frame: &FaceFrame, points: &[DVec3], aspect: f32, margin: f32) -> Framing {
        let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
        for p in points {
            let l = frame.to_local(*p);
            lo = lo.min(l);
            hi = hi.max(l);
        }
        if points.is_empty() {
            (lo, hi) = (DVec3::splat(-1.0), DVec3::splat(1.0));
        }
        let local_centre = (lo + hi) * 0.5;
        let size = (hi - lo).as_vec3();
        let left = frame.left();
        let target = (frame.origin
            + left * local_centre.x
            + frame.up * local_centre.y
            + frame.forward * local_centre.z)
            .as_vec3();
        let fov_y = 22f32.to_radians();
        let half_h = (size.y * 0.5).max(size.x * 0.5 / aspect) * margin;
        let depth = size.z.max(1e-6);
        let distance = half_h / (fov_y * 0.5).tan() + depth * 0.5;
        let (up, fwd, right) = (frame.up.as_vec3(), frame.forward.as_vec3(), left.as_vec3());
        Framing {
            eye: target + fwd * distance,
            target,
            up,
            fov_y,
            aspect,
            near: (distance - 4.0 * depth).max(distance * 0.05),
            far: distance + 6.0 * depth,
            key: (up * 0.9 - right * 0.55 + fwd * 0.45).normalize(),
            fill: (right * 0.6 + fwd * 0.8 - up * 0.1).normalize(),
            rim: (-fwd * 0.7 + up * 0.5 + right * 0.3).normalize(),
        }
    }

    /// Clip-from-world matrix in wgpu's clip space (y up, depth 0…1).
    pub fn view_proj(&self) -> Mat4 {
        // wgpu's clip space is D3D's: y up, depth 0…1.
        let view = glam::camera::rh::view::look_at_mat4(self.eye, self.target, self.up);
        let proj = glam::camera::rh::proj::directx::perspective(
            self.fov_y,
            self.aspect,
            self.near,
            self.far,
        );
        proj * view
    }

    /// The uniform block for shaders/render.wgsl, with `SKIN` as the albedo.
    pub fn uniform(&self) -> SceneUniform {
        let v = |x: Vec3| [x.x, x.y, x.z, 0.0];
        SceneUniform {
            view_proj: self.view_proj().to_cols_array_2d(),
            eye: [self.eye.x, self.eye.y, self.eye.z, 1.0],
            key: v(self.key),
            fill: v(self.fill),
            rim: v(self.rim),
            albedo: [SKIN[0], SKIN[1], SKIN[2], 1.0],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_framed_points_land_inside_the_picture() {
        let frame = FaceFrame::new(DVec3::ZERO, DVec3::Y, DVec3::Z).unwrap();
        let pts: Vec<DVec3> = [[-0.6, -1.0, 0.5], [0.6, 1.0, 0.5], [0.0, 0.0, 0.9]]
            .iter()
            .map(|p| DVec3::from_array(*p))
            .collect();
        let f = Framing::face(&frame, &pts, 16.0 / 9.0, 1.3);
        let m = f.view_proj();
        for p in &pts {
            let c = m * p.as_vec3().extend(1.0);
            let ndc = c.truncate() / c.w;
            assert!(ndc.x.abs() < 1.0 && ndc.y.abs() < 1.0, "{ndc}");
            assert!((0.0..1.0).contains(&ndc.z), "{ndc}");
        }
        // The face's height takes most of the picture: 1 / margin of it.
        let top = m * Vec3::new(0.0, 1.0, 0.5).extend(1.0);
        assert!(
            (top.y / top.w - 1.0 / 1.3).abs() < 0.05,
            "{}",
            top.y / top.w
        );
    }
}
