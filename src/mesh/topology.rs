//! Topology (placeholder until the mesh work lands).
use super::Mesh;
pub struct Topology {
    loops: Vec<Vec<u32>>,
}
impl Topology {
    pub fn new(_mesh: &Mesh) -> Topology {
        Topology { loops: Vec::new() }
    }
    pub fn boundary_loops(&self) -> &[Vec<u32>] {
        &self.loops
    }
}
