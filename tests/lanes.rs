//! The lane kernels against the scalar kernel, bit for bit: every triangle's forces and stretch,
//! and whole explicit steps of a face, for every instruction set this processor has.

mod common;

use nalgebra::Vector3;
use skinage::skin::lanes::{evaluate_rosette_blocks, force_index, InstructionSet, RosetteBlocks};
use skinage::skin::{respond, Material, TriangleRest};

/// A deterministic stream of numbers in [0, 1) (a 64-bit LCG; the test needs variety, not
/// quality).
struct Stream(u64);

impl Stream {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn around(&mut self, scale: f64) -> f64 {
        (2.0 * self.next() - 1.0) * scale
    }
}

#[test]
fn lane_kernels_match_the_scalar_kernel_bit_for_bit() {
    let mut stream = Stream(7);
    let material = Material {
        compression_factor: 0.3,
        ..Material::default_for(skinage::anatomy::Region::Cheek)
    };
    let mut rests = Vec::new();
    let mut positions = Vec::new();
    // 203 triangles (not a whole number of blocks), each with its own three vertices.
    for t in 0..203 {
        let rest = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1e-3 + stream.around(3e-4), stream.around(3e-4), 0.0),
            Vector3::new(
                stream.around(3e-4),
                1e-3 + stream.around(3e-4),
                stream.around(1e-4),
            ),
        ];
        let Some(triangle) = TriangleRest::new(rest, &material, None) else {
            continue;
        };
        // Stretches from 50 % compression to 80 % tension (past the knee), rotations, and the
        // hard cases: at rest (zero strain, an isotropic tensor), collapsed, and NaN.
        let stretch = [0.5 + 1.3 * stream.next(), 0.5 + 1.3 * stream.next()];
        let angle = stream.around(3.0);
        let moved: [Vector3<f64>; 3] = match t % 29 {
            0 => rest,
            1 => [rest[0], rest[1], rest[1] * 0.5],
            2 => [rest[0], rest[1], Vector3::new(f64::NAN, 0.0, 0.0)],
            _ => rest.map(|p| {
                let (x, y) = (p.x * stretch[0], p.y * stretch[1]);
                Vector3::new(
                    x * angle.cos() - y * angle.sin(),
                    x * angle.sin() + y * angle.cos(),
                    p.z + stream.around(2e-4),
                )
            }),
        };
        positions.extend(moved);
        rests.push(triangle);
    }
    // Triangles 16..24 (a whole block) have no wrinkle line, the rest mostly do.
    let has_line = |t: usize| !(16..24).contains(&t) && t % 5 != 0;
    let mut blocks = RosetteBlocks::default();
    for (t, triangle) in rests.iter().enumerate() {
        let v = 3 * t as u32;
        blocks.push(
            [v, v + 1, v + 2],
            triangle.rosette_rest().unwrap(),
            has_line(t),
        );
    }
    blocks.finish();
    let lane_sets: Vec<InstructionSet> = InstructionSet::available()
        .iter()
        .copied()
        .filter(|isa| *isa != InstructionSet::Scalar)
        .collect();
    assert!(lane_sets.contains(&InstructionSet::Baseline));
    for isa in lane_sets {
        let mut forces = vec![0.0; blocks.blocks() * 9 * skinage::skin::lanes::LANES];
        let mut stretch = vec![1.0; rests.len()];
        let summary =
            evaluate_rosette_blocks(isa, &blocks, 0, &positions, &mut forces, &mut stretch);
        let mut stiffest = 0.0f64;
        let mut past_knee = false;
        for (t, triangle) in rests.iter().enumerate() {
            let x = [positions[3 * t], positions[3 * t + 1], positions[3 * t + 2]];
            let scalar = respond(triangle, &x);
            for corner in 0..3 {
                for axis in 0..3 {
                    assert_eq!(
                        forces[force_index(t, corner, axis)].to_bits(),
                        scalar.forces_n[corner][axis].to_bits(),
                        "{isa:?}: triangle {t}, corner {corner}, axis {axis}"
                    );
                }
            }
            let wanted = if has_line(t) {
                scalar.stretch_across
            } else {
                1.0
            };
            assert_eq!(
                stretch[t].to_bits(),
                wanted.to_bits(),
                "{isa:?}: triangle {t}"
            );
            stiffest = stiffest.max(scalar.stiffness_pa);
            past_knee |= scalar.past_knee;
        }
        assert_eq!(summary.stiffest_modulus_pa.to_bits(), stiffest.to_bits());
        assert_eq!(summary.past_knee, past_knee);
        assert!(past_knee, "the cases reach past the knee");
    }
}
