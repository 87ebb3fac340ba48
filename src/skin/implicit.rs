//! The implicit integrator: backward Euler, Newton's method with conjugate gradients.
//!
//! For stiff skin, slivers and large steps, where the explicit limit is impractical (a scan's
//! 15 µm sliver holds the explicit step of the whole head below 1 µs). Each step solves
//! M·Δv = Δt·f(xₙ + Δt·(vₙ + Δv)) for Δv by Newton iterations; each Newton system
//! (M − Δt²·K)·δ = −g is solved by Jacobi-preconditioned conjugate gradients, K·p taken as the
//! directional derivative of the force, (f(x + εp) − f(x))/ε (matrix-free: the forces are the
//! gradient of an energy, so K is the symmetric Hessian). Masses are lumped (ρ·h·A): the paper's
//! two masses have no single mass matrix. Damping is then applied exactly, v ← v·e^(−Δt/τ).
//! Unconditionally stable for a convex energy; where compression makes it locally non-convex,
//! CG stops at the first direction of non-positive curvature and Newton continues from there.

// Index loops over several parallel per-vertex arrays read more plainly than five-way zips.
#![allow(clippy::needless_range_loop)]

use super::model::{Scratch, SkinModel, SkinState, StepSummary};
use nalgebra::Vector3;

/// How hard each implicit step tries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImplicitSettings {
    pub newton_iterations: usize,
    pub cg_iterations: usize,
    /// Newton stops when |g| ≤ tolerance · |Δt·f(xₙ)| (+ a floor); CG at the same relative level.
    pub tolerance: f64,
}

impl Default for ImplicitSettings {
    fn default() -> Self {
        ImplicitSettings {
            newton_iterations: 8,
            cg_iterations: 200,
            tolerance: 1e-6,
        }
    }
}

/// Work buffers of the implicit step, reused.
pub struct ImplicitWork {
    dv: Vec<Vector3<f64>>,
    x: Vec<Vector3<f64>>,
    f: Vec<Vector3<f64>>,
    f_probe: Vec<Vector3<f64>>,
    x_probe: Vec<Vector3<f64>>,
    g: Vec<Vector3<f64>>,
    r: Vec<Vector3<f64>>,
    z: Vec<Vector3<f64>>,
    p: Vec<Vector3<f64>>,
    ap: Vec<Vector3<f64>>,
    delta: Vec<Vector3<f64>>,
    stiffness: Vec<f64>,
    pub newton_iterations: u64,
    pub cg_iterations: u64,
}

impl ImplicitWork {
    pub fn new(model: &SkinModel) -> ImplicitWork {
        let n = model.vertex_count();
        let zero = vec![Vector3::zeros(); n];
        ImplicitWork {
            dv: zero.clone(),
            x: zero.clone(),
            f: zero.clone(),
            f_probe: zero.clone(),
            x_probe: zero.clone(),
            g: zero.clone(),
            r: zero.clone(),
            z: zero.clone(),
            p: zero.clone(),
            ap: zero.clone(),
            delta: zero,
            stiffness: model.stiffness_estimate_n_per_m(),
            newton_iterations: 0,
            cg_iterations: 0,
        }
    }
}

fn dot(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.dot(y)).sum()
}

/// One backward-Euler step of `dt_s`.
pub fn implicit_step(
    model: &SkinModel,
    state: &mut SkinState,
    scratch: &mut Scratch,
    work: &mut ImplicitWork,
    contractions: &[f64],
    dt_s: f64,
    settings: &ImplicitSettings,
) -> StepSummary {
    let n = model.vertex_count();
    let mass = &model.lumped_mass_kg;
    let free = |j: usize| mass[j] > 0.0;
    work.dv.iter_mut().for_each(|d| *d = Vector3::zeros());
    let mut reference = 0.0;
    for newton in 0..settings.newton_iterations {
        for j in 0..n {
            work.x[j] = state.positions_m[j] + (state.velocities_m_s[j] + work.dv[j]) * dt_s;
        }
        model.forces_into(&work.x, contractions, scratch, &mut work.f);
        for j in 0..n {
            work.g[j] = if free(j) {
                work.dv[j] * mass[j] - work.f[j] * dt_s
            } else {
                Vector3::zeros()
            };
        }
        let residual = dot(&work.g, &work.g).sqrt();
        if newton == 0 {
            reference = residual.max(1e-300);
        }
        work.newton_iterations += 1;
        if residual <= settings.tolerance * reference || residual < 1e-18 {
            break;
        }
        // CG on (M − Δt²K)·δ = −g, preconditioner diag(M + Δt²·k).
        let precondition =
            |j: usize, v: Vector3<f64>| v / (mass[j] + dt_s * dt_s * work.stiffness[j]).max(1e-300);
        for j in 0..n {
            work.delta[j] = Vector3::zeros();
            work.r[j] = -work.g[j];
            work.z[j] = if free(j) {
                precondition(j, work.r[j])
            } else {
                Vector3::zeros()
            };
            work.p[j] = work.z[j];
        }
        let mut rz = dot(&work.r, &work.z);
        let target = settings.tolerance * dot(&work.r, &work.r).sqrt();
        for _ in 0..settings.cg_iterations {
            work.cg_iterations += 1;
            let p_norm = dot(&work.p, &work.p).sqrt();
            if p_norm == 0.0 {
                break;
            }
            let x_norm = dot(&work.x, &work.x).sqrt() / (n as f64).sqrt();
            let eps = 1e-7 * x_norm.max(1e-3) / (p_norm / (n as f64).sqrt());
            for j in 0..n {
                work.x_probe[j] = work.x[j] + work.p[j] * (eps * dt_s);
            }
            model.forces_into(&work.x_probe, contractions, scratch, &mut work.f_probe);
            // (M − Δt²K)·p with K·(Δt·p) ≈ (f(x + ε·Δt·p) − f(x))/ε.
            for j in 0..n {
                work.ap[j] = if free(j) {
                    work.p[j] * mass[j] - (work.f_probe[j] - work.f[j]) * (dt_s / eps)
                } else {
                    Vector3::zeros()
                };
            }
            let curvature = dot(&work.p, &work.ap);
            if curvature <= 0.0 {
                break;
            }
            let alpha = rz / curvature;
            for j in 0..n {
                work.delta[j] += work.p[j] * alpha;
                work.r[j] -= work.ap[j] * alpha;
            }
            if dot(&work.r, &work.r).sqrt() <= target {
                break;
            }
            for j in 0..n {
                work.z[j] = if free(j) {
                    precondition(j, work.r[j])
                } else {
                    Vector3::zeros()
                };
            }
            let rz_next = dot(&work.r, &work.z);
            let beta = rz_next / rz;
            rz = rz_next;
            for j in 0..n {
                work.p[j] = work.z[j] + work.p[j] * beta;
            }
        }
        for j in 0..n {
            work.dv[j] += work.delta[j];
        }
    }
    for j in 0..n {
        if !free(j) {
            continue;
        }
        let v = state.velocities_m_s[j] + work.dv[j];
        state.positions_m[j] += v * dt_s;
        state.velocities_m_s[j] = v * (-dt_s / model.damping_time_s[j]).exp();
    }
    model.respond_into(&state.positions_m, scratch)
}
