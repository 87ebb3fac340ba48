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
//! CG stops at the first direction of non-positive curvature, and the line search keeps only a
//! Newton step that lowers the residual. Each CG solve stops at an inexact-Newton share of |g|:
//! a fixed 1e-6 asks the finite-difference products for more than they resolve.

// Index loops over several parallel per-vertex arrays read more plainly than five-way zips.
#![allow(clippy::needless_range_loop)]

use super::model::{Scratch, SkinModel, SkinState, StepSummary};
use nalgebra::Vector3;

/// How hard each implicit step tries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImplicitSettings {
    pub newton_iterations: usize,
    pub cg_iterations: usize,
    /// Newton stops when |g| ≤ tolerance · |g| at the step's start (+ a floor); each CG solve
    /// stops at its inexact-Newton share of |g| (see [`implicit_step`]).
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
    dv_trial: Vec<Vector3<f64>>,
    x_trial: Vec<Vector3<f64>>,
    f_trial: Vec<Vector3<f64>>,
    g_trial: Vec<Vector3<f64>>,
    stiffness: Vec<f64>,
    pub newton_iterations: u64,
    pub cg_iterations: u64,
    /// Newton steps halved by the line search.
    pub halvings: u64,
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
            delta: zero.clone(),
            dv_trial: zero.clone(),
            x_trial: zero.clone(),
            f_trial: zero.clone(),
            g_trial: zero,
            stiffness: model.stiffness_estimate_n_per_m(),
            newton_iterations: 0,
            cg_iterations: 0,
            halvings: 0,
        }
    }
}

fn dot(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.dot(y)).sum()
}

/// Largest share of the residual each Newton system is solved to (the inexact-Newton forcing
/// term's cap; it tightens as Newton converges).
const MAX_FORCING: f64 = 0.1;
/// Halvings of a Newton step before the step is given up on.
const MAX_HALVINGS: usize = 6;

/// Trial velocities `dv + lambda·delta`: positions, forces and residual into the trial buffers;
/// returns |g|.
#[allow(clippy::too_many_arguments)]
fn evaluate_trial(
    model: &SkinModel,
    state: &SkinState,
    scratch: &mut Scratch,
    work: &mut ImplicitWork,
    contractions: &[f64],
    dt_s: f64,
    lambda: f64,
) -> f64 {
    let mass = &model.lumped_mass_kg;
    for j in 0..model.vertex_count() {
        work.dv_trial[j] = work.dv[j] + work.delta[j] * lambda;
        work.x_trial[j] =
            state.positions_m[j] + (state.velocities_m_s[j] + work.dv_trial[j]) * dt_s;
    }
    model.forces_into(&work.x_trial, contractions, scratch, &mut work.f_trial);
    for j in 0..model.vertex_count() {
        work.g_trial[j] = if mass[j] > 0.0 {
            work.dv_trial[j] * mass[j] - work.f_trial[j] * dt_s
        } else {
            Vector3::zeros()
        };
    }
    dot(&work.g_trial, &work.g_trial).sqrt()
}

/// One backward-Euler step of `dt_s`.
///
/// Newton on g(Δv) = M·Δv − Δt·f(xₙ + Δt·(vₙ + Δv)) = 0, each system solved by CG only as far
/// as the Newton iterate needs (inexact Newton: to a share of |g| that falls from 0.1 as |g|
/// does), and each Newton step halved until |g| decreases (a backtracking line search on |g|:
/// where compression makes the energy non-convex a full step can overshoot, and a step that
/// never decreases |g| is not taken).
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
    work.delta.iter_mut().for_each(|d| *d = Vector3::zeros());
    let mut residual = evaluate_trial(model, state, scratch, work, contractions, dt_s, 0.0);
    std::mem::swap(&mut work.x, &mut work.x_trial);
    std::mem::swap(&mut work.f, &mut work.f_trial);
    std::mem::swap(&mut work.g, &mut work.g_trial);
    let reference = residual.max(1e-300);
    for _ in 0..settings.newton_iterations {
        if residual <= settings.tolerance * reference || residual < 1e-18 {
            break;
        }
        work.newton_iterations += 1;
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
        let forcing = (MAX_FORCING * (residual / reference).sqrt())
            .max(0.5 * settings.tolerance * reference / residual)
            .min(MAX_FORCING);
        let target = forcing * residual;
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
        let mut lambda = 1.0;
        let mut accepted = false;
        for _ in 0..=MAX_HALVINGS {
            let trial = evaluate_trial(model, state, scratch, work, contractions, dt_s, lambda);
            if trial < residual {
                residual = trial;
                accepted = true;
                break;
            }
            work.halvings += 1;
            lambda *= 0.5;
        }
        if !accepted {
            // No step along δ lowers |g|: keep the last iterate rather than climb.
            break;
        }
        std::mem::swap(&mut work.dv, &mut work.dv_trial);
        std::mem::swap(&mut work.x, &mut work.x_trial);
        std::mem::swap(&mut work.f, &mut work.f_trial);
        std::mem::swap(&mut work.g, &mut work.g_trial);
    }
    let damping = model.damping_factors(scratch, dt_s);
    for j in 0..n {
        if !free(j) {
            continue;
        }
        let v = state.velocities_m_s[j] + work.dv[j];
        state.positions_m[j] += v * dt_s;
        state.velocities_m_s[j] = v * damping[j];
    }
    model.respond_into(&state.positions_m, scratch)
}
