//! The markers' Voronoi diagram in the spherical projection (thesis §8.4.1), through spade's
//! Delaunay triangulation: cell owners, cell areas (eq. 8.29) and Sibson coordinates (eq. 8.30).
//!
//! A ring of bounding sites around the markers closes every marker's cell and stands for the
//! head that does not follow any marker: whatever weight a vertex takes from the ring is its
//! rigid share. Vertices outside the ring are left entirely to the rigid head motion.

use crate::error::{Error, Result};
use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

#[derive(Clone, Copy, Debug)]
struct Site {
    position: Point2<f64>,
    index: usize,
}

impl HasPosition for Site {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.position
    }
}

/// Sites bounding the markers: this many on a circle.
const RING_SITES: usize = 24;

/// The markers' Voronoi diagram with its bounding ring, in the spherical projection.
pub struct MarkerDiagram {
    triangulation: DelaunayTriangulation<Site>,
    /// Markers first, then the ring.
    pub sites: Vec<[f64; 2]>,
    /// Number of markers: the first `marker_count` sites; the rest are the ring.
    pub marker_count: usize,
    /// Centre and radius of the bounding ring.
    pub ring: ([f64; 2], f64),
}

impl MarkerDiagram {
    /// The diagram of `markers` (2D spherical coordinates) with its bounding ring, set two
    /// median marker spacings beyond the farthest marker. Markers that project onto one point
    /// are an error naming both.
    pub fn new(names: &[String], markers: &[[f64; 2]]) -> Result<MarkerDiagram> {
        let n = markers.len();
        if n < 3 {
            return Err(Error::invalid(
                "bind",
                format!("{n} markers; a Voronoi clustering needs at least 3"),
            ));
        }
        let mut spacing = Vec::with_capacity(n);
        for i in 0..n {
            let mut nearest = f64::INFINITY;
            for j in 0..n {
                if i != j {
                    nearest = nearest.min(dist(markers[i], markers[j]));
                }
            }
            if !(nearest > 1e-12) {
                let j = (0..n)
                    .find(|&j| j != i && dist(markers[i], markers[j]) <= 1e-12)
                    .unwrap_or(i);
                return Err(Error::invalid_field(
                    "bind",
                    format!("markers[{}]", names[i]),
                    format!(
                        "markers '{}' and '{}' project onto the same point of the face",
                        names[i], names[j]
                    ),
                ));
            }
            spacing.push(nearest);
        }
        spacing.sort_by(f64::total_cmp);
        let median = spacing[n / 2];
        let c = markers.iter().fold([0.0, 0.0], |a, m| {
            [a[0] + m[0] / n as f64, a[1] + m[1] / n as f64]
        });
        let radius = markers.iter().map(|m| dist(*m, c)).fold(0.0, f64::max) + 2.0 * median;
        let mut sites = markers.to_vec();
        for k in 0..RING_SITES {
            let a = std::f64::consts::TAU * k as f64 / RING_SITES as f64;
            sites.push([c[0] + radius * a.cos(), c[1] + radius * a.sin()]);
        }
        let triangulation = DelaunayTriangulation::bulk_load(
            sites
                .iter()
                .enumerate()
                .map(|(index, p)| Site {
                    position: Point2::new(p[0], p[1]),
                    index,
                })
                .collect(),
        )
        .map_err(|e| Error::invalid("bind", format!("Voronoi diagram of the markers: {e:?}")))?;
        Ok(MarkerDiagram {
            triangulation,
            sites,
            marker_count: n,
            ring: (c, radius),
        })
    }

    /// The site whose cell holds `p` (its nearest site); markers are `< marker_count`.
    pub fn owner(&self, p: [f64; 2]) -> usize {
        self.triangulation
            .nearest_neighbor(Point2::new(p[0], p[1]))
            .map_or(usize::MAX, |v| v.data().index)
    }

    /// Whether `p` lies inside the bounding ring.
    pub fn inside_ring(&self, p: [f64; 2]) -> bool {
        dist(p, self.ring.0) < self.ring.1
    }

    /// Area of each marker's cell (the polygon of the circumcentres around it; eq. 8.29 sums the
    /// same area as triangles about the cell's centre).
    pub fn cell_areas(&self) -> Vec<f64> {
        let mut area = vec![0.0; self.marker_count];
        for v in self.triangulation.vertices() {
            let i = v.data().index;
            if i >= self.marker_count {
                continue;
            }
            let corners: Option<Vec<Point2<f64>>> = v
                .out_edges()
                .map(|e| e.face().as_inner().map(|f| f.circumcenter()))
                .collect();
            // Markers lie inside the ring, so their cells are closed; an open one keeps 0.
            let Some(c) = corners else { continue };
            let mut twice = 0.0;
            for k in 0..c.len() {
                let (a, b) = (c[k], c[(k + 1) % c.len()]);
                twice += a.x * b.y - b.x * a.y;
            }
            area[i] = 0.5 * twice.abs();
        }
        area
    }

    /// Sibson coordinates of `p` over the sites (eq. 8.30): (site, weight) with weights summing
    /// to 1; empty outside the ring's hull.
    pub fn sibson(&self, p: [f64; 2], out: &mut Vec<(usize, f64)>) {
        let nn = self.triangulation.natural_neighbor();
        let mut raw: Vec<(FixedVertexHandle, f64)> = Vec::new();
        nn.get_weights(Point2::new(p[0], p[1]), &mut raw);
        out.clear();
        out.extend(
            raw.iter()
                .map(|(h, w)| (self.triangulation.vertex(*h).data().index, *w)),
        );
    }
}

/// Euclidean distance of two points in the projection (radians).
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> (Vec<String>, Vec<[f64; 2]>) {
        let mut pts = Vec::new();
        for y in 0..4 {
            for x in 0..4 {
                pts.push([x as f64 * 0.1 + 0.013 * (y as f64), y as f64 * 0.1]);
            }
        }
        ((0..pts.len()).map(|i| format!("m{i}")).collect(), pts)
    }

    #[test]
    fn sibson_is_a_partition_of_unity_with_linear_precision() {
        let (names, pts) = grid();
        let d = MarkerDiagram::new(&names, &pts).unwrap();
        let mut w = Vec::new();
        for p in [[0.12, 0.17], [0.05, 0.21], [0.3, 0.05], [-0.05, 0.1]] {
            d.sibson(p, &mut w);
            let sum: f64 = w.iter().map(|x| x.1).sum();
            assert!((sum - 1.0).abs() < 1e-12, "{p:?}: {sum}");
            let x: f64 = w.iter().map(|(s, v)| v * d.sites[*s][0]).sum();
            let y: f64 = w.iter().map(|(s, v)| v * d.sites[*s][1]).sum();
            assert!((x - p[0]).abs() < 1e-12 && (y - p[1]).abs() < 1e-12);
        }
        // At a marker: that marker alone, weight 1.
        d.sibson(pts[5], &mut w);
        assert_eq!(w, vec![(5, 1.0)]);
        assert_eq!(d.owner([0.101, 0.102]), 5);
        // Interior cells of a 0.1 grid are about 0.01 in area.
        let a = d.cell_areas();
        assert!((a[5] - 0.01).abs() < 2e-3, "{}", a[5]);
        assert!(a.iter().all(|x| *x > 0.0));
    }

    #[test]
    fn coincident_markers_are_named() {
        let (names, mut pts) = grid();
        pts[7] = pts[3];
        let e = MarkerDiagram::new(&names, &pts).err().unwrap().to_string();
        assert!(e.contains("'m3'") && e.contains("'m7'"), "{e}");
    }
}
