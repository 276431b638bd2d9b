//! Closest-point queries on a mesh surface, restricted to the parts that matter (the skin the
//! landmarks lie on, not teeth or eyeballs modelled apart): an R*-tree (rstar) over the
//! vertices finds the nearest one, and the closest point is sought on its triangles.

use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use crate::retarget::align::closest_on_triangle;
use glam::DVec3;
use rstar::primitives::GeomWithData;
use rstar::RTree;

/// Canonical vertices of the connected parts of the surface that hold any of `seeds`.
pub fn parts_holding(mesh: &Mesh, topo: &Topology, seeds: &[u32]) -> Vec<bool> {
    let mut keep = vec![false; mesh.vertex_count()];
    let mut stack: Vec<u32> = seeds
        .iter()
        .filter(|&&v| (v as usize) < mesh.vertex_count())
        .map(|&v| topo.weld[v as usize])
        .collect();
    while let Some(v) = stack.pop() {
        if std::mem::replace(&mut keep[v as usize], true) {
            continue;
        }
        stack.extend(topo.neighbours(v).iter().filter(|&&n| !keep[n as usize]));
    }
    keep
}

/// The closest point of the surface to a query.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// The closest point on the surface, mesh units.
    pub point: DVec3,
    /// Unit normal of the triangle the point lies on.
    pub normal: DVec3,
    /// Canonical vertex nearest to `point` among that triangle's.
    pub vertex: u32,
    /// The nearest vertex lies on a hole's rim: correspondences there are unreliable.
    pub on_boundary: bool,
}

/// A searchable surface.
pub struct Surface<'a> {
    mesh: &'a Mesh,
    topo: &'a Topology,
    tree: RTree<GeomWithData<[f64; 3], u32>>,
    boundary: Vec<bool>,
}

fn at(mesh: &Mesh, v: u32) -> DVec3 {
    glam::Vec3::from(mesh.positions[v as usize]).as_dvec3()
}

impl<'a> Surface<'a> {
    /// The canonical vertices marked in `keep` (indexed by vertex) become searchable.
    pub fn new(mesh: &'a Mesh, topo: &'a Topology, keep: &[bool]) -> Surface<'a> {
        let points = (0..mesh.vertex_count() as u32)
            .filter(|&v| topo.weld[v as usize] == v && keep[v as usize])
            .map(|v| GeomWithData::new(at(mesh, v).to_array(), v))
            .collect();
        let mut boundary = vec![false; mesh.vertex_count()];
        for e in &topo.boundary_edges {
            boundary[e[0] as usize] = true;
            boundary[e[1] as usize] = true;
        }
        Surface {
            mesh,
            topo,
            tree: RTree::bulk_load(points),
            boundary,
        }
    }

    /// The closest point on the triangles around the nearest searchable vertex.
    pub fn closest(&self, p: DVec3) -> Option<Hit> {
        let nearest = self.tree.nearest_neighbor(p.to_array())?.data;
        Some(self.on_triangles_of(nearest, p))
    }

    /// The nearest searchable vertices to `p`, nearest first, that `accept` takes.
    pub fn nearest_accepted(
        &self,
        p: DVec3,
        limit: usize,
        mut accept: impl FnMut(u32) -> bool,
    ) -> Option<Hit> {
        self.tree
            .nearest_neighbor_iter(p.to_array())
            .take(limit)
            .map(|g| g.data)
            .find(|&v| accept(v))
            .map(|v| self.on_triangles_of(v, p))
    }

    fn on_triangles_of(&self, v: u32, p: DVec3) -> Hit {
        let mut best = Hit {
            point: at(self.mesh, v),
            normal: DVec3::ZERO,
            vertex: v,
            on_boundary: self.boundary[v as usize],
        };
        let mut best_d = f64::INFINITY;
        for &t in self.topo.triangles_of(v) {
            let tri = self.mesh.triangles[t as usize];
            let [a, b, c] = tri.map(|i| at(self.mesh, i));
            let q = closest_on_triangle(p, a, b, c);
            let d = q.distance_squared(p);
            if d < best_d {
                best_d = d;
                best.point = q;
                best.normal = (b - a).cross(c - a).normalize_or_zero();
            }
        }
        best
    }

    /// The searchable vertex's position.
    pub fn position(&self, v: u32) -> DVec3 {
        at(self.mesh, v)
    }
}
