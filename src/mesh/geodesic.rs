//! Distances along the surface: Dijkstra over the welded edge graph. Edge paths overestimate the
//! true geodesic by a few per cent on a triangulated surface, which is plenty to tell which side
//! of a mouth or an eye a vertex lies on (a path has to go around a hole, not across it).

use super::topology::Topology;
use super::Mesh;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

#[derive(PartialEq)]
struct Entry(f32, u32);

impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    // Min-heap on distance.
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Edge-graph distance of every vertex from the nearest of `sources`, searched only up to
/// `limit` (vertices farther away, or unreachable, get `f32::INFINITY`). Bounding the search
/// keeps it local: a lip or eyelid needs a few thousand vertices of a million-vertex mesh.
/// Vertices marked in `cut` (canonical ids) are reached but never passed through: a cut along
/// a closed mouth's lip line splits the surface as an open mouth's hole would.
pub fn surface_distances(
    mesh: &Mesh,
    topo: &Topology,
    sources: &[u32],
    limit: f32,
    cut: Option<&[bool]>,
) -> Vec<f32> {
    let (dist, _) = dijkstra(mesh, topo, sources, limit, cut, None);
    // Every welded copy takes its canonical vertex's distance.
    (0..mesh.vertex_count())
        .map(|v| dist[topo.weld[v] as usize])
        .collect()
}

/// The shortest edge path from `from` to `to`, as canonical vertex ids from `from`'s end;
/// `None` when `to` is not reachable within `limit`.
pub fn shortest_path(
    mesh: &Mesh,
    topo: &Topology,
    from: u32,
    to: u32,
    limit: f32,
) -> Option<Vec<u32>> {
    let n = mesh.vertex_count();
    if from as usize >= n || to as usize >= n {
        return None;
    }
    let goal = topo.weld[to as usize];
    let (dist, previous) = dijkstra(mesh, topo, &[from], limit, None, Some(goal));
    if !dist[goal as usize].is_finite() {
        return None;
    }
    let mut path = vec![goal];
    let mut v = goal;
    while let Some(p) = previous[v as usize] {
        path.push(p);
        v = p;
    }
    path.reverse();
    Some(path)
}

/// Distances by canonical id and each vertex's predecessor; stops early at `goal`.
fn dijkstra(
    mesh: &Mesh,
    topo: &Topology,
    sources: &[u32],
    limit: f32,
    cut: Option<&[bool]>,
    goal: Option<u32>,
) -> (Vec<f32>, Vec<Option<u32>>) {
    let n = mesh.vertex_count();
    let mut dist = vec![f32::INFINITY; n];
    let mut previous = vec![None; n];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        if (s as usize) < n {
            let c = topo.weld[s as usize];
            dist[c as usize] = 0.0;
            heap.push(Entry(0.0, c));
        }
    }
    let pos = |v: u32| glam::Vec3::from(mesh.positions[v as usize]);
    while let Some(Entry(d, v)) = heap.pop() {
        if d > dist[v as usize] {
            continue;
        }
        if Some(v) == goal {
            break;
        }
        if d > 0.0 && cut.is_some_and(|c| c[v as usize]) {
            continue;
        }
        for &w in topo.neighbours(v) {
            let nd = d + pos(v).distance(pos(w));
            if nd < dist[w as usize] && nd <= limit {
                dist[w as usize] = nd;
                previous[w as usize] = Some(v);
                heap.push(Entry(nd, w));
            }
        }
    }
    (dist, previous)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_follow_edges_and_stop_at_the_limit() {
        // A strip of unit squares along x: 0-1-2-3 on the bottom, 4-5-6-7 on top.
        let mut positions = Vec::new();
        for y in 0..2 {
            for x in 0..4 {
                positions.push([x as f32, y as f32, 0.0]);
            }
        }
        let mut triangles = Vec::new();
        for x in 0..3u32 {
            triangles.push([x, x + 1, x + 5]);
            triangles.push([x, x + 5, x + 4]);
        }
        let mesh = Mesh {
            positions,
            triangles,
            ..Mesh::default()
        };
        let topo = Topology::new(&mesh);
        let d = surface_distances(&mesh, &topo, &[0], 2.5, None);
        assert_eq!(d[0], 0.0);
        assert!((d[3] - 3.0).abs() < 1e-6 || d[3].is_infinite());
        assert!((d[2] - 2.0).abs() < 1e-6);
        assert!((d[5] - 2f32.sqrt()).abs() < 1e-6);
        assert!(d[3].is_infinite(), "beyond the limit");
        let path = shortest_path(&mesh, &topo, 0, 3, 10.0).unwrap();
        assert_eq!(path, vec![0, 1, 2, 3]);
        // Cutting the strip across at 1 and 5 separates its two ends.
        let mut cut = vec![false; 8];
        cut[1] = true;
        cut[5] = true;
        let d = surface_distances(&mesh, &topo, &[0], 10.0, Some(&cut));
        assert!(
            d[1].is_finite() && d[5].is_finite(),
            "cut vertices are reached"
        );
        assert!(d[2].is_infinite() && d[6].is_infinite(), "but not passed");
    }
}
