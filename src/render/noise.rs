//! Deterministic noise for the skin layers: every value is a pure hash of integer lattice
//! coordinates and a seed (splitmix64's finaliser), so no generator state, call order or thread
//! count can change a texel or a pixel.

use nalgebra::Point3;

/// A hash of three lattice coordinates and a seed to [0, 1).
pub fn hash3(x: i64, y: i64, z: i64, seed: u64) -> f64 {
    (hash3_bits(x, y, z, seed) >> 11) as f64 / (1u64 << 53) as f64
}

/// The 64 mixed bits behind [`hash3`].
pub fn hash3_bits(x: i64, y: i64, z: i64, seed: u64) -> u64 {
    let mut h = (x as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add((z as u64).wrapping_mul(0x1656_67B1_9E37_79F9))
        .wrapping_add(seed.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// Smooth value noise in [0, 1) over space, with lattice cells `cell_m` metres across.
pub fn value_noise3(p: Point3<f64>, cell_m: f64, seed: u64) -> f64 {
    let q = p.coords / cell_m;
    let base = q.map(f64::floor);
    let f = q - base;
    let smooth = f.map(|t| t * t * (3.0 - 2.0 * t));
    let (ix, iy, iz) = (base.x as i64, base.y as i64, base.z as i64);
    let corner = |dx: i64, dy: i64, dz: i64| hash3(ix + dx, iy + dy, iz + dz, seed);
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let x00 = lerp(corner(0, 0, 0), corner(1, 0, 0), smooth.x);
    let x10 = lerp(corner(0, 1, 0), corner(1, 1, 0), smooth.x);
    let x01 = lerp(corner(0, 0, 1), corner(1, 0, 1), smooth.x);
    let x11 = lerp(corner(0, 1, 1), corner(1, 1, 1), smooth.x);
    lerp(lerp(x00, x10, smooth.y), lerp(x01, x11, smooth.y), smooth.z)
}

/// 0 below `edge0`, 1 above `edge1`, a smooth cubic between.
pub fn smoothstep(edge0: f64, edge1: f64, x: f64) -> f64 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// A standard normal deviate from two uniforms in (0, 1) (Box–Muller, cosine branch).
pub fn normal_deviate(u1: f64, u2: f64) -> f64 {
    let u1 = u1.max(1e-12);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Three independent smooth value noises in [0, 1) over space at once, lattice cells `cell_m`
/// metres across: each corner's one hash gives the three components (21 bits each), so the
/// vector costs what one [`value_noise3`] does.
pub fn value_noise3_vector(p: Point3<f64>, cell_m: f64, seed: u64) -> [f64; 3] {
    let q = p.coords / cell_m;
    let base = q.map(f64::floor);
    let f = q - base;
    let smooth = f.map(|t| t * t * (3.0 - 2.0 * t));
    let (ix, iy, iz) = (base.x as i64, base.y as i64, base.z as i64);
    let corner = |dx: i64, dy: i64, dz: i64| {
        let bits = hash3_bits(ix + dx, iy + dy, iz + dz, seed);
        let field = |shift: u32| ((bits >> shift) & 0x1F_FFFF) as f64 / 2_097_152.0;
        [field(0), field(21), field(42)]
    };
    let lerp = |a: [f64; 3], b: [f64; 3], t: f64| std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t);
    let x00 = lerp(corner(0, 0, 0), corner(1, 0, 0), smooth.x);
    let x10 = lerp(corner(0, 1, 0), corner(1, 1, 0), smooth.x);
    let x01 = lerp(corner(0, 0, 1), corner(1, 0, 1), smooth.x);
    let x11 = lerp(corner(0, 1, 1), corner(1, 1, 1), smooth.x);
    lerp(lerp(x00, x10, smooth.y), lerp(x01, x11, smooth.y), smooth.z)
}
