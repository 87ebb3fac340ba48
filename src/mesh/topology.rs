//! Edge adjacency, computed by sorting (no hash order anywhere).

use super::VertexId;

/// An undirected edge, smaller vertex first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct EdgeKey(pub VertexId, pub VertexId);

impl EdgeKey {
    pub fn new(a: VertexId, b: VertexId) -> Self {
        if a <= b {
            EdgeKey(a, b)
        } else {
            EdgeKey(b, a)
        }
    }
}

/// Every distinct edge of the triangles with the number of triangles using it, sorted by edge.
pub fn edge_triangle_counts(triangles: &[[VertexId; 3]]) -> Vec<(EdgeKey, u32)> {
    let mut edges: Vec<EdgeKey> = triangles
        .iter()
        .flat_map(|&[a, b, c]| [EdgeKey::new(a, b), EdgeKey::new(b, c), EdgeKey::new(c, a)])
        .collect();
    edges.sort_unstable();
    let mut counts: Vec<(EdgeKey, u32)> = Vec::with_capacity(edges.len() / 2 + 1);
    for edge in edges {
        match counts.last_mut() {
            Some((last, n)) if *last == edge => *n += 1,
            _ => counts.push((edge, 1)),
        }
    }
    counts
}
