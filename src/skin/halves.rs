//! Two halves of a large mesh that step without waiting for each other.
//!
//! The explicit step is a vertex pass (forces → new positions) and a triangle pass (new
//! positions → forces). Run as two parallel loops, every thread waits at the end of each for
//! the slowest, and on a virtual machine a thread that falls asleep between them costs a
//! wake-up each time. Split at a vertex index s instead: a triangle whose vertices all lie below
//! s (the first half's *interior*) needs only vertices the first half has just moved, and one
//! whose vertices all lie at or above s only the second half's. So each half moves its vertices
//! and at once evaluates its interior triangles, with no wait in between; the triangles that
//! straddle s (the *seam*) are evaluated after both halves are done, before the next step's
//! vertex pass needs them. That is one join per step instead of two or three.
//!
//! Every triangle and every vertex does exactly the arithmetic it does in the plain step, so
//! the results are the same bits; only the schedule differs.

use super::lanes::{BlockKernel, TriangleBlocks, LANES};

/// Where the halves part, in blocks of [`LANES`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Halves {
    /// Vertex blocks `0..second_vertex_block` are the first half's, the rest (and the vertices
    /// past the last whole block) the second's.
    pub second_vertex_block: usize,
    /// Rosette triangle blocks `0..rosette[0]` use only first-half vertices, blocks
    /// `rosette[1]..` only second-half ones; those between are the seam.
    pub rosette: [usize; 2],
    /// The same for the principal triangle blocks.
    pub principal: [usize; 2],
}

/// The largest seam worth splitting for, as a fraction of all triangle blocks: the seam runs on
/// one thread after the halves.
const LARGEST_SEAM: f64 = 0.05;

impl Halves {
    /// The halves of a mesh with `vertex_blocks` whole blocks of vertices, or `None` where the
    /// triangles' order does not follow the vertices' closely enough to leave a small seam.
    pub fn new<R: BlockKernel, P: BlockKernel>(
        rosette: &TriangleBlocks<R>,
        principal: &TriangleBlocks<P>,
        vertex_blocks: usize,
    ) -> Option<Halves> {
        let mut block_ends: Vec<usize> = (0..rosette.blocks())
            .map(|b| rosette.vertex_span(b..b + 1).end)
            .chain((0..principal.blocks()).map(|b| principal.vertex_span(b..b + 1).end))
            .collect();
        if block_ends.is_empty() || vertex_blocks < 2 {
            return None;
        }
        // Half the triangle blocks end below the median end: split there, on a block boundary
        // (so each half advances whole blocks) and inside the whole blocks (so the vertices past
        // them are the second half's).
        let middle = block_ends.len() / 2;
        let median_end = *block_ends.select_nth_unstable(middle).1;
        let second_vertex_block = (median_end / LANES).clamp(1, vertex_blocks - 1);
        let split = second_vertex_block * LANES;
        let halves = Halves {
            second_vertex_block,
            rosette: parts(rosette, split),
            principal: parts(principal, split),
        };
        let seam =
            (halves.rosette[1] - halves.rosette[0]) + (halves.principal[1] - halves.principal[0]);
        (seam as f64 <= LARGEST_SEAM * block_ends.len() as f64).then_some(halves)
    }
}

/// The blocks of `triangles` before the first that uses a vertex at or past `split`, and the
/// first of the blocks from which on every one uses only vertices at or past it.
fn parts<K: BlockKernel>(triangles: &TriangleBlocks<K>, split: usize) -> [usize; 2] {
    let blocks = triangles.blocks();
    let first = (0..blocks)
        .find(|&b| triangles.vertex_span(b..b + 1).end > split)
        .unwrap_or(blocks);
    let second = (first..blocks)
        .rev()
        .find(|&b| triangles.vertex_span(b..b + 1).start < split)
        .map_or(first, |b| b + 1);
    [first, second]
}
