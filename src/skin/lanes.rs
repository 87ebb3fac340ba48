//! The membrane kernels written once for any number of lanes: [`f64`] for one triangle (what
//! [`super::kernel::respond`] evaluates) and [`LANES`] triangles at a time (what the explicit
//! step evaluates) — [`rosette`] and [`principal`], behind [`BlockKernel`], over rest data laid
//! out by column in [`TriangleBlocks`].
//!
//! Every lane type performs the same sequence of IEEE-754 operations (+, −, ×, ÷, √, |·|, max
//! and comparisons, each correctly rounded, never fused: Rust does not contract a·b + c), and
//! branches are per-lane selects of values computed the same way (a block skips a select only
//! where its mask holds in every lane, so that the select would return its value unchanged: a
//! block whose triangles are all alive, or in [`super::advance`] whose vertices all have mass).
//! So a triangle's forces are bit for bit the same whichever lane, width or instruction set
//! computes them, and the stage hashes do not depend on the machine: `tests/lanes.rs` checks
//! each kernel in lanes against the scalar one bit for bit (random, compressed, crushed,
//! knee-crossing, isotropic, collapsed and NaN triangles), and a whole face's steps against the
//! scalar reference [`InstructionSet::Scalar`]; the golden hashes, recorded before the lanes
//! existed, still hold.
//!
//! Lane types: [`Lanes`], a plain array whose operations are loops the compiler vectorises
//! (for the baseline), and, driven by explicit intrinsics, `Ymm`, two AVX2 registers, and
//! `Zmm`, one AVX-512 register; these two also gather a block's points and forces by
//! instruction ([`Wide::gather`]). Each lane type's every operation is checked against f64's,
//! lane by lane, on zeros, NaN, infinities and a subnormal (the tests below).
//! The block loops are compiled for each and the step picks the widest the processor has at run
//! time ([`InstructionSet::best`]). The hot code is written with macros and `#[inline(always)]`
//! functions, never closures: a closure the inliner left out of an instruction-set variant kept
//! that variant at scalar speed, twice, silently; the `face_step` benchmark would show it again.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Triangles the explicit step evaluates at once.
pub const LANES: usize = 8;

/// The arithmetic the rosette kernel needs, lane by lane.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn splat(value: f64) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// [`f64::max`] per lane (a NaN loses to a number).
    fn max(self, other: Self) -> Self;
    /// The larger of two numbers, per lane, for operands that are never NaN (moduli, 0/1
    /// flags): [`Real::max`] without its NaN handling where a lane type can skip it.
    #[inline(always)]
    fn max_number(self, other: Self) -> Self {
        self.max(other)
    }

    /// A condition per lane.
    type Mask: Copy;
    /// Per lane: `self <= bound` (false for a NaN, as every comparison here).
    fn le(self, bound: Self) -> Self::Mask;
    fn ge(self, bound: Self) -> Self::Mask;
    fn gt(self, bound: Self) -> Self::Mask;
    /// Per lane: `self == other`.
    fn eq(self, other: Self) -> Self::Mask;
    /// Per lane: `if mask { then } else { otherwise }`.
    fn select(mask: Self::Mask, then: Self, otherwise: Self) -> Self;
    /// Per lane: `if mask { self + addend } else { self }` (one masked add where a lane type
    /// has it).
    #[inline(always)]
    fn add_where(self, mask: Self::Mask, addend: Self) -> Self {
        Self::select(mask, self + addend, self)
    }
    /// Whether `mask` holds in every lane.
    fn all(mask: Self::Mask) -> bool;

    /// Per lane: `if self <= bound { then } else { otherwise }` (a NaN takes `otherwise`).
    #[inline(always)]
    fn if_le(self, bound: Self, then: Self, otherwise: Self) -> Self {
        Self::select(self.le(bound), then, otherwise)
    }
    /// Per lane: `if self >= bound { then } else { otherwise }`.
    #[inline(always)]
    fn if_ge(self, bound: Self, then: Self, otherwise: Self) -> Self {
        Self::select(self.ge(bound), then, otherwise)
    }
    /// Per lane: `if self > bound { then } else { otherwise }`.
    #[inline(always)]
    fn if_gt(self, bound: Self, then: Self, otherwise: Self) -> Self {
        Self::select(self.gt(bound), then, otherwise)
    }
}

impl Real for f64 {
    #[inline(always)]
    fn splat(value: f64) -> f64 {
        value
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    #[inline(always)]
    fn max(self, other: f64) -> f64 {
        f64::max(self, other)
    }
    type Mask = bool;
    #[inline(always)]
    fn le(self, bound: f64) -> bool {
        self <= bound
    }
    #[inline(always)]
    fn ge(self, bound: f64) -> bool {
        self >= bound
    }
    #[inline(always)]
    fn gt(self, bound: f64) -> bool {
        self > bound
    }
    #[inline(always)]
    fn eq(self, other: f64) -> bool {
        self == other
    }
    #[inline(always)]
    fn select(mask: bool, then: f64, otherwise: f64) -> f64 {
        if mask {
            then
        } else {
            otherwise
        }
    }
    #[inline(always)]
    fn all(mask: bool) -> bool {
        mask
    }
}

/// `Lanes([e(0), …, e(LANES − 1)])` for `lanewise!(|l| e(l))`: a loop the compiler unrolls and
/// vectorises. Macros, not closures: a closure the inliner leaves out of the instruction-set
/// variants leaves the kernel scalar around it (it once halved the step's speed).
macro_rules! lanewise {
    (|$l:ident| $e:expr) => {{
        let mut values = [0.0; $crate::skin::lanes::LANES];
        for $l in 0..$crate::skin::lanes::LANES {
            values[$l] = $e;
        }
        $crate::skin::lanes::Lanes(values)
    }};
}

/// `[c(0), …, c(LANES − 1)]` for `lanes_where!(|l| c(l))`, as [`lanewise!`].
macro_rules! lanes_where {
    (|$l:ident| $e:expr) => {{
        let mut values = [false; $crate::skin::lanes::LANES];
        for $l in 0..$crate::skin::lanes::LANES {
            values[$l] = $e;
        }
        values
    }};
}

/// `[e(0), e(1), e(2)]` for `three!(|k| e(k))`.
macro_rules! three {
    (|$k:ident| $e:expr) => {
        [
            {
                let $k = 0;
                $e
            },
            {
                let $k = 1;
                $e
            },
            {
                let $k = 2;
                $e
            },
        ]
    };
}
pub(crate) use three;

/// [`LANES`] values, one per triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lanes(pub [f64; LANES]);

macro_rules! lane_operator {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $method(self, other: Lanes) -> Lanes {
                lanewise!(|l| self.0[l] $op other.0[l])
            }
        }
    };
}
lane_operator!(Add, add, +);
lane_operator!(Sub, sub, -);
lane_operator!(Mul, mul, *);
lane_operator!(Div, div, /);

impl Neg for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn neg(self) -> Lanes {
        lanewise!(|l| -self.0[l])
    }
}

impl Real for Lanes {
    #[inline(always)]
    fn splat(value: f64) -> Lanes {
        Lanes([value; LANES])
    }
    #[inline(always)]
    fn sqrt(self) -> Lanes {
        lanewise!(|l| self.0[l].sqrt())
    }
    #[inline(always)]
    fn abs(self) -> Lanes {
        lanewise!(|l| self.0[l].abs())
    }
    #[inline(always)]
    fn max(self, other: Lanes) -> Lanes {
        lanewise!(|l| self.0[l].max(other.0[l]))
    }
    type Mask = [bool; LANES];
    #[inline(always)]
    fn le(self, bound: Lanes) -> [bool; LANES] {
        lanes_where!(|l| self.0[l] <= bound.0[l])
    }
    #[inline(always)]
    fn ge(self, bound: Lanes) -> [bool; LANES] {
        lanes_where!(|l| self.0[l] >= bound.0[l])
    }
    #[inline(always)]
    fn gt(self, bound: Lanes) -> [bool; LANES] {
        lanes_where!(|l| self.0[l] > bound.0[l])
    }
    #[inline(always)]
    fn eq(self, other: Lanes) -> [bool; LANES] {
        lanes_where!(|l| self.0[l] == other.0[l])
    }
    #[inline(always)]
    fn select(mask: [bool; LANES], then: Lanes, otherwise: Lanes) -> Lanes {
        lanewise!(|l| if mask[l] { then.0[l] } else { otherwise.0[l] })
    }
    #[inline(always)]
    fn all(mask: [bool; LANES]) -> bool {
        mask.iter().all(|&m| m)
    }
}

/// A [`Real`] of [`LANES`] lanes that loads from and stores to plain arrays: what the block
/// loops are written in. [`Lanes`] in the baseline variants; `Ymm` in the AVX2 ones and `Zmm`
/// in the AVX-512 ones (by explicit intrinsics, so that no inlining or vector-width choice of
/// the compiler can leave the kernel scalar).
pub trait Wide: Real {
    fn from_array(values: [f64; LANES]) -> Self;
    fn to_array(self) -> [f64; LANES];
    /// `[values[at[0] + offset], …, values[at[LANES − 1] + offset]]` (one gather instruction
    /// where a lane type has it).
    ///
    /// # Safety
    /// Every `at[l] + offset` must be below `values.len()`, and that at most `i32::MAX` (a
    /// gather's indices are signed 32-bit).
    #[inline(always)]
    unsafe fn gather(values: &[f64], at: &[u32; LANES], offset: usize) -> Self {
        let mut lanes = [0.0; LANES];
        for (lane, &a) in lanes.iter_mut().zip(at) {
            // SAFETY: the caller's contract.
            *lane = unsafe { *values.get_unchecked(a as usize + offset) };
        }
        Self::from_array(lanes)
    }

    /// The points `xyz[3·(at[l] − first) ..][..3]` by axis: x, y and z of each lane.
    ///
    /// # Safety
    /// Every `at[l] − first` must be a point of `xyz` (`first <= at[l]` and
    /// `3·(at[l] − first) + 2 < xyz.len()`), and `xyz.len()` at most `i32::MAX`.
    #[inline(always)]
    unsafe fn gather_points(xyz: &[f64], at: &[u32; LANES], first: u32) -> [Self; 3] {
        let mut axes = [[0.0; LANES]; 3];
        for (l, &a) in at.iter().enumerate() {
            let p = 3 * (a - first) as usize;
            for (axis, values) in axes.iter_mut().enumerate() {
                // SAFETY: the caller's contract.
                values[l] = unsafe { *xyz.get_unchecked(p + axis) };
            }
        }
        axes.map(Self::from_array)
    }
}

impl Wide for Lanes {
    #[inline(always)]
    fn from_array(values: [f64; LANES]) -> Lanes {
        Lanes(values)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; LANES] {
        self.0
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use zmm::Zmm;

#[cfg(target_arch = "x86_64")]
mod zmm;

#[cfg(target_arch = "x86_64")]
pub(crate) use ymm::Ymm;

#[cfg(target_arch = "x86_64")]
mod ymm;

/// The two-phase law's constants for a triangle (Pa, Pa, strain, factor).
#[derive(Debug, Clone, Copy)]
pub struct Law<R> {
    pub e1_pa: R,
    pub e2_pa: R,
    pub transition_strain: R,
    pub compression_factor: R,
}

impl<R: Real> Law<R> {
    /// The law as four columns: E1, E2, ε_t, κ.
    fn columns(&self) -> [R; 4] {
        [
            self.e1_pa,
            self.e2_pa,
            self.transition_strain,
            self.compression_factor,
        ]
    }

    /// The law from four columns: E1, E2, ε_t, κ.
    #[inline(always)]
    fn from_columns(c: &[R]) -> Law<R> {
        Law {
            e1_pa: c[0],
            e2_pa: c[1],
            transition_strain: c[2],
            compression_factor: c[3],
        }
    }

    /// Stress along one principal axis, Pa (compression scaled by κ).
    #[inline(always)]
    pub fn stress_pa(&self, strain: R) -> R {
        let magnitude = strain.abs();
        let stress = magnitude.if_le(
            self.transition_strain,
            self.e1_pa * magnitude,
            self.e1_pa * self.transition_strain + self.e2_pa * (magnitude - self.transition_strain),
        );
        // −(σ·κ) is σ·(−κ) to the bit.
        strain.if_ge(R::splat(0.0), stress, stress * -self.compression_factor)
    }

    /// The tangent modulus at `strain`, Pa (κ-scaled in compression).
    #[inline(always)]
    pub fn tangent_pa(&self, strain: R) -> R {
        let modulus = strain
            .abs()
            .if_le(self.transition_strain, self.e1_pa, self.e2_pa);
        strain.if_ge(R::splat(0.0), modulus, modulus * self.compression_factor)
    }
}

/// Eigen-decomposition of a symmetric 2×2 [[a, b], [b, c]]: (λ₁ ≥ λ₂, unit eigenvector of λ₁).
#[inline(always)]
pub fn symmetric_eigen<R: Real>(a: R, b: R, c: R) -> (R, R, [R; 2]) {
    let mean = R::splat(0.5) * (a + c);
    let radius = (R::splat(0.25) * (a - c) * (a - c) + b * b).sqrt();
    let (l1, l2) = (mean + radius, mean - radius);
    // Of the two rows of A − λ₂I (both ∥ the eigenvector), the longer is the better conditioned.
    let first_row = (a - l2).abs().ge((c - l2).abs());
    let x = R::select(first_row, a - l2, b);
    let y = R::select(first_row, b, c - l2);
    let norm = (x * x + y * y).sqrt();
    // An isotropic strain has every direction principal: take x.
    let isotropic = radius.le(R::splat(1e-300));
    (
        l1,
        l2,
        [
            R::select(isotropic, R::splat(1.0), x / norm),
            R::select(isotropic, R::splat(0.0), y / norm),
        ],
    )
}

/// Corner positions, m, one lane per triangle: `[corner][axis]`.
pub type Corners<R> = [[R; 3]; 3];

/// A rosette triangle's rest data: D⁻¹ (column-major: d00, d10, d01, d11), h·A₀ (m³) and its law.
#[derive(Debug, Clone, Copy)]
pub struct RosetteRest<R> {
    pub rest_inverse: [R; 4],
    pub thickness_area_m3: R,
    pub law: Law<R>,
}

/// The stretch ratio across the wrinkle line of a rosette triangle whose smaller principal
/// Green strain is `strain_across`: √(1 + 2E₂) (1 for a collapsed triangle, whose strains
/// read 0). Apart from the kernel, since only triangles with a wrinkle line need it.
#[inline(always)]
pub fn rosette_stretch_across<R: Real>(strain_across: R) -> R {
    (R::splat(1.0) + R::splat(2.0) * strain_across)
        .max(R::splat(0.0))
        .sqrt()
}

/// What the rosette kernel returns, lane by lane.
#[derive(Debug, Clone, Copy)]
pub struct RosetteResponse<R> {
    /// Forces on corners 0, 1, 2, N (`[corner][axis]`).
    pub forces_n: [[R; 3]; 3],
    /// Principal Green strains, larger first.
    pub strains: [R; 2],
    pub stress_pa: [R; 2],
    pub stiffness_pa: R,
    /// 1 past the knee, 0 before it.
    pub past_knee: R,
}

/// `value` where the triangle is alive, `dead` where it collapsed.
#[inline(always)]
fn live<R: Real>(alive: R::Mask, value: R, dead: f64) -> R {
    R::select(alive, value, R::splat(dead))
}

#[inline(always)]
fn dot<R: Real>(a: [R; 3], b: [R; 3]) -> R {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn combine<R: Real>(a: [R; 3], wa: R, b: [R; 3], wb: R) -> [R; 3] {
    three!(|k| a[k] * wa + b[k] * wb)
}

/// Whether the triangle at `x` has (numerically) nonzero area (not where it collapsed or is
/// NaN): |e₁ × e₂|² > 10⁻³⁶·|e₁|²·|e₂|², as [`super::kernel::respond`] tests it.
#[inline(always)]
pub fn alive<R: Real>(x: &Corners<R>) -> R::Mask {
    let e1: [R; 3] = three!(|k| x[1][k] - x[0][k]);
    let e2: [R; 3] = three!(|k| x[2][k] - x[0][k]);
    let normal = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    let twice_area_sq = dot(normal, normal);
    let threshold = R::splat(1e-36) * dot(e1, e1) * dot(e2, e2);
    twice_area_sq.gt(threshold)
}

/// The rosette kernel (see [`super::kernel`]): F = [e₁ e₂]·D⁻¹, E = ½(FᵀF − I), the law on E's
/// principal values, forces −h·A₀·F·S·D⁻ᵀ.
#[inline(always)]
pub fn rosette<R: Real>(rest: &RosetteRest<R>, x: &Corners<R>) -> RosetteResponse<R> {
    let zero = R::splat(0.0);
    let e1: [R; 3] = three!(|k| x[1][k] - x[0][k]);
    let e2: [R; 3] = three!(|k| x[2][k] - x[0][k]);
    let alive = alive(x);

    let [d00, d10, d01, d11] = rest.rest_inverse;
    let fa = combine(e1, d00, e2, d10);
    let fb = combine(e1, d01, e2, d11);
    let half = R::splat(0.5);
    let one = R::splat(1.0);
    let (exx, eyy, exy) = (
        half * (dot(fa, fa) - one),
        half * (dot(fb, fb) - one),
        half * dot(fa, fb),
    );
    let (l1, l2, [c, s]) = symmetric_eigen(exx, exy, eyy);
    let law = &rest.law;
    let (s1, s2) = (law.stress_pa(l1), law.stress_pa(l2));
    // S = s1·v vᵀ + s2·w wᵀ, w ⊥ v.
    let s11 = s1 * c * c + s2 * s * s;
    let s22 = s1 * s * s + s2 * c * c;
    let s12 = (s1 - s2) * c * s;
    let pa = combine(fa, s11, fb, s12);
    let pb = combine(fa, s12, fb, s22);
    // −(t·h) is t·(−h) to the bit (a product's sign is its factors'), one negation for six.
    let minus_h_a0 = -rest.thickness_area_m3;
    let (t1, t2) = (combine(pa, d00, pb, d01), combine(pa, d10, pb, d11));
    let f1: [R; 3] = three!(|k| t1[k] * minus_h_a0);
    let f2: [R; 3] = three!(|k| t2[k] * minus_h_a0);
    let f0: [R; 3] = three!(|k| -(f1[k] + f2[k]));
    let knee = l1
        .abs()
        .max(l2.abs())
        .if_gt(law.transition_strain, one, zero);
    // Tangent moduli are never NaN (each is a material modulus, maybe times κ).
    let stiffness_pa = law.tangent_pa(l1).max_number(law.tangent_pa(l2));
    let forces_n = [f0, f1, f2];
    if R::all(alive) {
        // Nothing to zero (nearly always): the selects below would return these same values.
        return RosetteResponse {
            forces_n,
            strains: [l1, l2],
            stress_pa: [s1, s2],
            stiffness_pa,
            past_knee: knee,
        };
    }
    RosetteResponse {
        forces_n: three!(|c| three!(|k| live(alive, forces_n[c][k], 0.0))),
        strains: [live(alive, l1, 0.0), live(alive, l2, 0.0)],
        stress_pa: [live(alive, s1, 0.0), live(alive, s2, 0.0)],
        stiffness_pa: live(alive, stiffness_pa, 0.0),
        past_knee: live(alive, knee, 0.0),
    }
}

/// A principal triangle's rest data: the wrinkle segment's ends, each as the corner its edge
/// starts at (0, 1 or 2, as a number) and the ratio along that edge; the segment's rest length,
/// m; h·A₀, m³; and its law.
#[derive(Debug, Clone, Copy)]
pub struct PrincipalRest<R> {
    pub ends: [[R; 2]; 2],
    pub rest_segment_m: R,
    pub thickness_area_m3: R,
    pub law: Law<R>,
}

/// What the principal kernel returns, lane by lane.
#[derive(Debug, Clone, Copy)]
pub struct PrincipalResponse<R> {
    pub forces_n: [[R; 3]; 3],
    /// εx = λ − 1 along the wrinkle segment and εy = 1/λ − 1 across it.
    pub strains: [R; 2],
    pub stress_pa: [R; 2],
    /// 1/λ.
    pub stretch_across: R,
    pub stiffness_pa: R,
    pub past_knee: R,
}

/// The principal measure's floor on the stretch along the wrinkle segment. Incompressibility at
/// constant thickness gives the stretch across as 1/λ, so the energy grows as 1/λ and its forces
/// as 1/λ³ when the segment is crushed (a triangle folded over by its neighbours), without bound.
/// Below a stretch of ½ — 100 % strain across, far past any knee and any expression — the energy
/// continues as its tangent parabola (C¹; `tests/skin.rs` checks the force by hand arithmetic).
pub const CRUSH_STRETCH: f64 = 0.5;

/// Corner `k` of each lane (k = 0, 1, 2 held as a number).
#[inline(always)]
fn corner_at<R: Real>(x: &Corners<R>, k: R) -> [R; 3] {
    let half = R::splat(0.5);
    three!(|a| k.if_le(half, x[0][a], k.if_le(R::splat(1.5), x[1][a], x[2][a])))
}

/// An end of the wrinkle segment, `[k, r]`: the point at ratio r along the edge from corner k
/// to the next corner round, x[k] + (x[k + 1] − x[k])·r.
#[inline(always)]
fn segment_end<R: Real>(x: &Corners<R>, [k, r]: [R; 2]) -> [R; 3] {
    let a = corner_at(x, k);
    let next = k + R::splat(1.0);
    let b = corner_at(x, next.if_gt(R::splat(2.5), R::splat(0.0), next));
    three!(|i| a[i] + (b[i] - a[i]) * r)
}

/// The principal kernel (see [`super::kernel`]): λ = |P′Q′|/|P₁Q₁|, the law along and (through
/// λy = 1/λ) across, and the energy's gradient as a pair of opposite forces along the segment
/// shared between the ends of the edges it cuts. The caller has checked the triangle is not
/// collapsed (the block loop selects a collapsed lane's zeros itself).
#[inline(always)]
pub fn principal<R: Real>(rest: &PrincipalRest<R>, x: &Corners<R>) -> PrincipalResponse<R> {
    let zero = R::splat(0.0);
    let one = R::splat(1.0);
    let (p, q) = (segment_end(x, rest.ends[0]), segment_end(x, rest.ends[1]));
    let segment: [R; 3] = three!(|i| q[i] - p[i]);
    let length = dot(segment, segment).sqrt();
    let stretch = (length / rest.rest_segment_m).max(R::splat(1e-9));
    let (along, across) = (stretch - one, one / stretch - one);
    // Below the crush floor the energy continues as its tangent parabola at the floor: forces
    // stay finite and grow linearly instead of as 1/λ³.
    let evaluated = stretch.max(R::splat(CRUSH_STRETCH));
    let law = &rest.law;
    let (sa, sb) = (
        law.stress_pa(evaluated - one),
        law.stress_pa(one / evaluated - one),
    );
    // dW/dλ per unit rest volume: w′(εx) − w′(εy)/λ².
    let squared = evaluated * evaluated;
    let dw = sa - sb / squared;
    let curvature = law.tangent_pa(evaluated - one)
        + law.tangent_pa(one / evaluated - one) / (squared * squared)
        + R::splat(2.0) * sb / (evaluated * squared);
    let crushed = R::splat(CRUSH_STRETCH).gt(stretch);
    let dw = R::select(crushed, dw + curvature * (stretch - evaluated), dw);
    let along_segment: [R; 3] = three!(|i| segment[i] / length);
    let has_length = length.gt(zero);
    // A segment of zero length has no direction: take edge 1's. Its ends lie on two edges, so
    // only a collapsed triangle's has none; the root and divisions are formed only where some
    // lane needs them.
    let unit = if R::all(has_length) {
        along_segment
    } else {
        let e1: [R; 3] = three!(|i| x[1][i] - x[0][i]);
        let e1_length = dot(e1, e1).sqrt();
        three!(|i| R::select(has_length, along_segment[i], e1[i] / e1_length))
    };
    let scale = rest.thickness_area_m3 * dw / rest.rest_segment_m;
    let pull: [R; 3] = three!(|i| unit[i] * scale);
    // The end Q′ (ends[1]) is pulled back by −pull, P′ (ends[0]) by +pull: each end's share
    // goes to the two corners of its edge, added in that order.
    let mut forces_n = [[zero; 3]; 3];
    for (end, sign) in [(rest.ends[0], 1.0), (rest.ends[1], -1.0)] {
        let [k, r] = end;
        let shares = [
            (k, R::splat(sign) * (one - r)),
            (k + one, R::splat(sign) * r),
        ];
        for (at, share) in shares {
            // `at` is 0..=3, a whole number; corner 3 is corner 0.
            let at = at.if_gt(R::splat(2.5), zero, at);
            for (c, force) in forces_n.iter_mut().enumerate() {
                let here = at.eq(R::splat(c as f64));
                for i in 0..3 {
                    force[i] = force[i].add_where(here, pull[i] * share);
                }
            }
        }
    }
    PrincipalResponse {
        forces_n,
        strains: [along, across],
        stress_pa: [sa, sb],
        stretch_across: one / stretch,
        stiffness_pa: law
            .tangent_pa(along)
            .max_number(law.tangent_pa(one / evaluated - one) / squared),
        past_knee: along
            .abs()
            .max(across.abs())
            .if_gt(law.transition_strain, one, zero),
    }
}

/// The most f64 of rest data a kind of triangle keeps.
pub const MAX_COLUMNS: usize = 10;

/// A kind of triangle the block loop evaluates: its rest data as columns of f64 and its
/// kernel, lane by lane.
pub trait BlockKernel {
    /// Columns used, of [`MAX_COLUMNS`].
    const COLUMNS: usize;
    /// The triangle's columns, if it is of this kind.
    fn columns(rest: &super::kernel::TriangleRest) -> Option<[f64; MAX_COLUMNS]>;
    fn evaluate<W: Wide>(columns: &[W; MAX_COLUMNS], x: &Corners<W>) -> BlockResponse<W>;
    /// The stretch across the wrinkle line from [`BlockResponse::stretch_source`].
    fn stretch_across<W: Wide>(source: W) -> W;
}

/// What the block loop keeps of a kernel's response.
#[derive(Debug, Clone, Copy)]
pub struct BlockResponse<W> {
    pub forces_n: [[W; 3]; 3],
    /// What [`BlockKernel::stretch_across`] makes the stretch from (evaluated only for blocks
    /// with a wrinkle line).
    pub stretch_source: W,
    pub stiffness_pa: W,
    pub past_knee: W,
}

/// Rosette triangles: D⁻¹ (d00, d10, d01, d11), h·A₀, E1, E2, ε_t, κ.
pub struct RosetteKernel;

impl BlockKernel for RosetteKernel {
    const COLUMNS: usize = 9;
    fn columns(rest: &super::kernel::TriangleRest) -> Option<[f64; MAX_COLUMNS]> {
        let r = rest.rosette_rest()?;
        let [d00, d10, d01, d11] = r.rest_inverse;
        let [e1, e2, transition, compression] = r.law.columns();
        Some([
            d00,
            d10,
            d01,
            d11,
            r.thickness_area_m3,
            e1,
            e2,
            transition,
            compression,
            0.0,
        ])
    }
    #[inline(always)]
    fn evaluate<W: Wide>(c: &[W; MAX_COLUMNS], x: &Corners<W>) -> BlockResponse<W> {
        let rest = RosetteRest {
            rest_inverse: [c[0], c[1], c[2], c[3]],
            thickness_area_m3: c[4],
            law: Law::from_columns(&c[5..9]),
        };
        let r = rosette(&rest, x);
        BlockResponse {
            forces_n: r.forces_n,
            stretch_source: r.strains[1],
            stiffness_pa: r.stiffness_pa,
            past_knee: r.past_knee,
        }
    }
    #[inline(always)]
    fn stretch_across<W: Wide>(source: W) -> W {
        rosette_stretch_across(source)
    }
}

/// Principal triangles: the two ends (corner, ratio), the rest segment, h·A₀, E1, E2, ε_t, κ.
pub struct PrincipalKernel;

impl BlockKernel for PrincipalKernel {
    const COLUMNS: usize = 10;
    fn columns(rest: &super::kernel::TriangleRest) -> Option<[f64; MAX_COLUMNS]> {
        let r = rest.principal_rest()?;
        let [e1, e2, transition, compression] = r.law.columns();
        Some([
            r.ends[0][0],
            r.ends[0][1],
            r.ends[1][0],
            r.ends[1][1],
            r.rest_segment_m,
            r.thickness_area_m3,
            e1,
            e2,
            transition,
            compression,
        ])
    }
    #[inline(always)]
    fn evaluate<W: Wide>(c: &[W; MAX_COLUMNS], x: &Corners<W>) -> BlockResponse<W> {
        let rest = PrincipalRest {
            ends: [[c[0], c[1]], [c[2], c[3]]],
            rest_segment_m: c[4],
            thickness_area_m3: c[5],
            law: Law::from_columns(&c[6..10]),
        };
        let alive = alive(x);
        let r = principal(&rest, x);
        if W::all(alive) {
            // The selects below would return these same values.
            return BlockResponse {
                forces_n: r.forces_n,
                stretch_source: r.stretch_across,
                stiffness_pa: r.stiffness_pa,
                past_knee: r.past_knee,
            };
        }
        BlockResponse {
            // `three!`, not `array::map`: a closure is compiled outside the target features,
            // and the lane operations in it would become calls.
            forces_n: three!(|c| three!(|a| live(alive, r.forces_n[c][a], 0.0))),
            stretch_source: live(alive, r.stretch_across, 1.0),
            stiffness_pa: live(alive, r.stiffness_pa, 0.0),
            past_knee: live(alive, r.past_knee, 0.0),
        }
    }
    #[inline(always)]
    fn stretch_across<W: Wide>(source: W) -> W {
        source
    }
}

/// Triangles of one kind laid out for [`LANES`]-wide evaluation: one array per column, padded
/// to whole blocks with copies of the last triangle (whose results are computed and never
/// read).
#[derive(Debug, Clone)]
pub struct TriangleBlocks<K> {
    /// Triangles held (before padding).
    pub count: usize,
    corner_vertices: [Vec<u32>; 3],
    /// 1 for a triangle with a wrinkle line (whose stretch across it is wanted), else 0.
    wrinkle_line: Vec<f64>,
    /// Whether any triangle of block b has a wrinkle line.
    block_has_line: Vec<bool>,
    columns: Vec<Vec<f64>>,
    /// Per block, the smallest vertex index its triangles use and one past the largest.
    block_vertices: Vec<[u32; 2]>,
    kind: std::marker::PhantomData<K>,
}

/// The rosette triangles in blocks.
pub type RosetteBlocks = TriangleBlocks<RosetteKernel>;
/// The principal triangles in blocks.
pub type PrincipalBlocks = TriangleBlocks<PrincipalKernel>;

impl<K: BlockKernel> Default for TriangleBlocks<K> {
    fn default() -> Self {
        TriangleBlocks {
            count: 0,
            corner_vertices: Default::default(),
            wrinkle_line: Vec::new(),
            block_has_line: Vec::new(),
            columns: vec![Vec::new(); K::COLUMNS],
            block_vertices: Vec::new(),
            kind: std::marker::PhantomData,
        }
    }
}

/// Forces of one block of [`LANES`] triangles: `[corner·3 + axis][lane]`, N.
pub const BLOCK_VALUES: usize = 9 * LANES;

/// Where a force component of the triangle at position `position` lies in a block-laid-out
/// force buffer.
#[inline]
pub fn force_index(position: usize, corner: usize, axis: usize) -> usize {
    (position / LANES) * BLOCK_VALUES + (corner * 3 + axis) * LANES + position % LANES
}

impl<K: BlockKernel> TriangleBlocks<K> {
    /// Adds a triangle with corners `vertices` (which must index the positions every later
    /// evaluation is given) if it is of this kind; false if it is not.
    pub fn push(
        &mut self,
        vertices: [u32; 3],
        rest: &super::kernel::TriangleRest,
        wrinkle_line: bool,
    ) -> bool {
        let Some(columns) = K::columns(rest) else {
            return false;
        };
        self.wrinkle_line.push(if wrinkle_line { 1.0 } else { 0.0 });
        for (k, v) in vertices.into_iter().enumerate() {
            self.corner_vertices[k].push(v);
        }
        for (column, value) in self.columns.iter_mut().zip(columns) {
            column.push(value);
        }
        self.count += 1;
        true
    }

    /// Pads to whole blocks (call once, after the last [`push`](Self::push)).
    pub fn finish(&mut self) {
        let padded = self.count.div_ceil(LANES) * LANES;
        let pad = |values: &mut Vec<f64>| {
            if let Some(&last) = values.last() {
                values.resize(padded, last);
            }
        };
        self.columns.iter_mut().for_each(pad);
        pad(&mut self.wrinkle_line);
        self.block_has_line = self
            .wrinkle_line
            .chunks(LANES)
            .map(|block| block.iter().any(|&line| line > 0.5))
            .collect();
        for v in &mut self.corner_vertices {
            if let Some(&last) = v.last() {
                v.resize(padded, last);
            }
        }
        self.block_vertices = (0..self.blocks())
            .map(|b| {
                let block = b * LANES..(b + 1) * LANES;
                let corners = || self.corner_vertices.iter().flat_map(|c| &c[block.clone()]);
                [
                    corners().copied().min().unwrap_or(0),
                    corners().map(|&v| v + 1).max().unwrap_or(0),
                ]
            })
            .collect();
    }

    pub fn blocks(&self) -> usize {
        self.count.div_ceil(LANES)
    }

    /// The vertex indices blocks `blocks` use: from the smallest to one past the largest.
    pub fn vertex_span(&self, blocks: std::ops::Range<usize>) -> std::ops::Range<usize> {
        let spans = &self.block_vertices[blocks];
        let start = spans.iter().map(|s| s[0]).min().unwrap_or(0);
        let end = spans.iter().map(|s| s[1]).max().unwrap_or(0);
        start as usize..end.max(start) as usize
    }
}

/// The widest instruction set the lane kernel was compiled for that this processor has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InstructionSet {
    Avx512,
    Avx2,
    /// [`Lanes`] compiled for the baseline target.
    Baseline,
    /// One triangle and one vertex at a time, by the scalar kernel: the reference.
    Scalar,
}

impl InstructionSet {
    /// Every instruction set this processor can run, widest first, then the scalar reference
    /// (detected once).
    pub fn available() -> &'static [InstructionSet] {
        static AVAILABLE: std::sync::OnceLock<Vec<InstructionSet>> = std::sync::OnceLock::new();
        AVAILABLE.get_or_init(|| {
            let mut sets = Vec::new();
            #[cfg(target_arch = "x86_64")]
            {
                // The AVX-512 variants are compiled with AVX2 and FMA too (a gather's indices
                // are formed in AVX2).
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    sets.push(InstructionSet::Avx512);
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    sets.push(InstructionSet::Avx2);
                }
            }
            sets.push(InstructionSet::Baseline);
            sets.push(InstructionSet::Scalar);
            sets
        })
    }

    /// The widest available.
    pub fn best() -> InstructionSet {
        InstructionSet::available()[0]
    }
}

/// What a force pass found: the stiffest tangent modulus in effect (Pa) and whether any
/// triangle is past its knee — maxima, exact and independent of the order they are taken in.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepSummary {
    pub stiffest_modulus_pa: f64,
    pub past_knee: bool,
}

impl StepSummary {
    /// What two passes found together. Max and logical or are exact and order-free, so a
    /// reduction in any order (over threads, over halves) gives the same summary.
    pub fn and(self, other: StepSummary) -> StepSummary {
        StepSummary {
            stiffest_modulus_pa: self.stiffest_modulus_pa.max(other.stiffest_modulus_pa),
            past_knee: self.past_knee || other.past_knee,
        }
    }
}

/// Evaluates blocks `first_block..first_block + forces.len() / BLOCK_VALUES` of `triangles` at
/// `positions`, the positions of vertices `first_vertex..first_vertex + positions.len()`: their
/// forces into `forces` (block layout, see [`force_index`]) and their
/// stretch across the wrinkle line into `stretch_across` (one per triangle, from triangle
/// `first_block·LANES`, padding left out) — for the triangles with a wrinkle line; the others'
/// entries are left as they are (1 in a [`super::model::Scratch`]), and blocks without a line
/// skip computing it.
///
/// # Panics
/// If these blocks use a vertex outside `first_vertex..first_vertex + positions.len()`.
pub fn evaluate_blocks<K: BlockKernel>(
    isa: InstructionSet,
    triangles: &TriangleBlocks<K>,
    first_block: usize,
    positions: &[nalgebra::Vector3<f64>],
    first_vertex: usize,
    forces: &mut [f64],
    stretch_across: &mut [f64],
) -> StepSummary {
    let range = first_block..first_block + forces.len() / BLOCK_VALUES;
    let span = triangles.vertex_span(range.clone());
    assert!(
        3 * positions.len() <= i32::MAX as usize,
        "{} positions are more than a gather can index",
        positions.len()
    );
    assert!(
        range.is_empty()
            || (span.start >= first_vertex && span.end <= first_vertex + positions.len()),
        "triangle blocks {range:?} use vertices {span:?}, outside the {} positions from {first_vertex}",
        positions.len()
    );
    let at = Positions {
        xyz: bytemuck::cast_slice(positions),
        first_vertex: first_vertex as u32,
    };
    match isa {
        #[cfg(target_arch = "x86_64")]
        InstructionSet::Avx512 if InstructionSet::available().contains(&isa) => {
            // SAFETY: the processor has these features (checked just above).
            unsafe { blocks_avx512(triangles, first_block, at, forces, stretch_across) }
        }
        #[cfg(target_arch = "x86_64")]
        InstructionSet::Avx2 if InstructionSet::available().contains(&isa) => {
            // SAFETY: as above.
            unsafe { blocks_avx2(triangles, first_block, at, forces, stretch_across) }
        }
        _ => blocks::<K, Lanes>(triangles, first_block, at, forces, stretch_across),
    }
}

/// The positions of vertices `first_vertex..first_vertex + xyz.len() / 3`, m, which hold
/// every vertex the blocks being evaluated use ([`evaluate_blocks`] asserts it).
#[derive(Clone, Copy)]
struct Positions<'a> {
    /// x, y, z of each vertex in turn.
    xyz: &'a [f64],
    first_vertex: u32,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn blocks_avx512<K: BlockKernel>(
    triangles: &TriangleBlocks<K>,
    first_block: usize,
    positions: Positions<'_>,
    forces: &mut [f64],
    stretch_across: &mut [f64],
) -> StepSummary {
    blocks::<K, Zmm>(triangles, first_block, positions, forces, stretch_across)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn blocks_avx2<K: BlockKernel>(
    triangles: &TriangleBlocks<K>,
    first_block: usize,
    positions: Positions<'_>,
    forces: &mut [f64],
    stretch_across: &mut [f64],
) -> StepSummary {
    blocks::<K, Ymm>(triangles, first_block, positions, forces, stretch_across)
}

#[inline(always)]
fn blocks<K: BlockKernel, W: Wide>(
    triangles: &TriangleBlocks<K>,
    first_block: usize,
    positions: Positions<'_>,
    forces: &mut [f64],
    stretch_across: &mut [f64],
) -> StepSummary {
    let mut stiffest = W::splat(0.0);
    let mut knee = W::splat(0.0);
    for (i, out) in forces.chunks_exact_mut(BLOCK_VALUES).enumerate() {
        let base = (first_block + i) * LANES;
        // SAFETY: the block's vertices lie in `positions` (asserted by `evaluate_blocks`, the
        // one caller; padding repeats pushed indices).
        let x = unsafe {
            [
                corner_points::<W>(&triangles.corner_vertices[0], base, positions),
                corner_points::<W>(&triangles.corner_vertices[1], base, positions),
                corner_points::<W>(&triangles.corner_vertices[2], base, positions),
            ]
        };
        // A loop of the kernel's constant count, unrolled: the columns stay in registers.
        let mut columns = [W::splat(0.0); MAX_COLUMNS];
        for (c, column) in columns.iter_mut().enumerate().take(K::COLUMNS) {
            *column = load::<W>(&triangles.columns[c], base);
        }
        let r = K::evaluate(&columns, &x);
        for (row, values) in out.chunks_exact_mut(LANES).enumerate() {
            values.copy_from_slice(&r.forces_n[row / 3][row % 3].to_array());
        }
        if triangles.block_has_line[first_block + i] {
            let line = load::<W>(&triangles.wrinkle_line, base);
            let stretch = line.if_gt(
                W::splat(0.5),
                K::stretch_across(r.stretch_source),
                W::splat(1.0),
            );
            let from = i * LANES;
            let live = (triangles.count - base).min(LANES);
            stretch_across[from..from + live].copy_from_slice(&stretch.to_array()[..live]);
        }
        stiffest = stiffest.max_number(r.stiffness_pa);
        knee = knee.max_number(r.past_knee);
    }
    StepSummary {
        stiffest_modulus_pa: stiffest.to_array().into_iter().fold(0.0, f64::max),
        past_knee: knee.to_array().iter().any(|&k| k > 0.5),
    }
}

/// One block's values of a per-triangle quantity.
#[inline(always)]
pub(crate) fn load<W: Wide>(values: &[f64], base: usize) -> W {
    W::from_array(
        values[base..base + LANES]
            .try_into()
            .expect("a whole block"),
    )
}

/// One block's corner positions, by axis.
///
/// # Safety
/// Every vertex index in the block must lie in `positions` ([`evaluate_blocks`] asserts that of
/// all the blocks it evaluates, once).
#[inline(always)]
unsafe fn corner_points<W: Wide>(
    vertices: &[u32],
    base: usize,
    positions: Positions<'_>,
) -> [W; 3] {
    let vertices: &[u32; LANES] = vertices[base..base + LANES]
        .try_into()
        .expect("a whole block");
    // SAFETY: every v − first_vertex is a position (the function's contract), and
    // xyz.len() = 3·positions.len() <= i32::MAX (asserted by `evaluate_blocks`).
    unsafe { W::gather_points(positions.xyz, vertices, positions.first_vertex) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Zeros of both signs, NaN, infinities, a subnormal and ordinary numbers.
    const SPECIAL: [f64; LANES] = [
        0.0,
        -0.0,
        1.5,
        -2.25,
        f64::NAN,
        f64::INFINITY,
        -f64::INFINITY,
        1e-310,
    ];

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    fn assert_lanes(what: &str, got: impl Wide, want: impl Fn(usize) -> f64) {
        for (l, value) in got.to_array().into_iter().enumerate() {
            assert!(
                same(value, want(l)),
                "{what}, lane {l}: {value} where f64 gives {}",
                want(l)
            );
        }
    }

    /// Every operation of `W`, lane by lane, against f64's on every pair of special values.
    fn matches_f64<W: Wide>() {
        let a = SPECIAL;
        for shift in 0..LANES {
            let b: [f64; LANES] = std::array::from_fn(|l| SPECIAL[(l + shift) % LANES]);
            let (x, y) = (W::from_array(a), W::from_array(b));
            assert_lanes("+", x + y, |l| a[l] + b[l]);
            assert_lanes("−", x - y, |l| a[l] - b[l]);
            assert_lanes("×", x * y, |l| a[l] * b[l]);
            assert_lanes("÷", x / y, |l| a[l] / b[l]);
            assert_lanes("neg", -y, |l| -b[l]);
            assert_lanes("sqrt", y.sqrt(), |l| b[l].sqrt());
            assert_lanes("abs", y.abs(), |l| b[l].abs());
            // Of +0 and −0, f64::max may return either (its documentation leaves it open, and
            // it differs between scalar and vector code); no kernel takes the max of zeros of
            // opposite signs.
            let opposite_zeros =
                |l: usize| a[l] == 0.0 && b[l] == 0.0 && a[l].to_bits() != b[l].to_bits();
            let max = x.max(y).to_array();
            assert_lanes("max", W::from_array(max), |l| {
                if opposite_zeros(l) {
                    max[l]
                } else {
                    a[l].max(b[l])
                }
            });
            let pick = |m: W::Mask| W::select(m, x, y);
            assert_lanes(
                "le",
                pick(x.le(y)),
                |l| if a[l] <= b[l] { a[l] } else { b[l] },
            );
            assert_lanes(
                "ge",
                pick(x.ge(y)),
                |l| if a[l] >= b[l] { a[l] } else { b[l] },
            );
            assert_lanes(
                "gt",
                pick(x.gt(y)),
                |l| if a[l] > b[l] { a[l] } else { b[l] },
            );
            assert_lanes(
                "eq",
                pick(x.eq(y)),
                |l| if a[l] == b[l] { a[l] } else { b[l] },
            );
            let sum = x.add_where(x.gt(y), y);
            assert_lanes("add_where", sum, |l| {
                if a[l] > b[l] {
                    a[l] + b[l]
                } else {
                    a[l]
                }
            });
            assert!(!W::all(x.eq(y)));
            let numbers: [f64; LANES] = std::array::from_fn(|l| b[l].abs().min(1e300));
            let z = W::from_array(numbers);
            assert_lanes("max_number", z.max_number(W::splat(1.5)), |l| {
                numbers[l].max(1.5)
            });
        }
        assert!(W::all(W::splat(1.0).eq(W::splat(1.0))));
        let values: Vec<f64> = (0..60).map(f64::from).collect();
        let at = [9, 0, 3, 17, 5, 5, 12, 1];
        // SAFETY: every index + 2 and every 3·(index − 0) + 2 lies in the 60 values.
        let gathered = unsafe { W::gather(&values, &at, 2) };
        assert_lanes("gather", gathered, |l| values[at[l] as usize + 2]);
        // SAFETY: as above.
        let points = unsafe { W::gather_points(&values, &at, 0) };
        for (axis, lanes) in points.into_iter().enumerate() {
            assert_lanes("gather_points", lanes, |l| {
                values[3 * at[l] as usize + axis]
            });
        }
    }

    #[test]
    fn every_lane_type_does_what_f64_does_lane_by_lane() {
        matches_f64::<Lanes>();
        #[cfg(target_arch = "x86_64")]
        {
            let sets = InstructionSet::available();
            if sets.contains(&InstructionSet::Avx2) {
                matches_f64::<Ymm>();
            }
            if sets.contains(&InstructionSet::Avx512) {
                matches_f64::<Zmm>();
            }
        }
    }
}
