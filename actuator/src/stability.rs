//! Linearised closed-loop stability along the travel.
//!
//! The closed loop (mechanics + position PID + current PI) is written as a smooth ODE
//! x' = f(x): the controller as its continuous-time equivalent (its 10 kHz rate is far above
//! the loop bandwidths), the screw as ideal, Coulomb friction and the limits left out (at an
//! interior equilibrium the limits are inactive; friction and efficiency losses only dissipate).
//! Its Jacobian at each equilibrium is taken by central differences and its eigenvalues by
//! nalgebra. An equilibrium is stable when every eigenvalue has a negative real part.
//! States: force-aided/no-spring [theta, omega, i, I_pos, I_cur]; existing
//! [theta, omega, i, phi, phi_dot, I_pos, I_cur].

use crate::model::{Actuator, Diaphragm, Variant};
use crate::params::ActuatorParams;
use nalgebra::{Complex, DMatrix, DVector};

/// One linearised equilibrium.
#[derive(Debug, Clone)]
pub struct EquilibriumPoint {
    /// Motor angle, rad.
    pub motor_angle_rad: f64,
    /// Lever angle, rad.
    pub lever_angle_rad: f64,
    /// Piston travel, mm.
    pub piston_mm: f64,
    /// Clutch normal force, N.
    pub normal_force_n: f64,
    /// Eigenvalues, 1/s.
    pub eigenvalues: Vec<Complex<f64>>,
    /// Largest real part, 1/s.
    pub max_real: f64,
}

impl EquilibriumPoint {
    /// All eigenvalues in the open left half-plane.
    pub fn stable(&self) -> bool {
        self.max_real < 0.0
    }
}

struct Loop<'a> {
    act: &'a Actuator,
    p: &'a ActuatorParams,
    theta_ref: f64,
}

impl Loop<'_> {
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        let c = &self.p.controller;
        let d = &self.act.drive;
        let ex = self.act.variant() == Variant::ExistingProduction;
        let (theta, omega, i) = (x[0], x[1], x[2]);
        let (phi, phid, ip, ic) = if ex {
            (x[3], x[4], x[5], x[6])
        } else {
            (0.0, 0.0, x[3], x[4])
        };
        let e = self.theta_ref - theta;
        let iref = c.position_kp_a_per_rad * e + ip - c.position_kd_a_s_per_rad * omega;
        let u = c.current_kp_v_per_a * (iref - i) + ic;
        let force = self.act.nut_force_at(theta, phi);
        let mut dx = DVector::zeros(x.len());
        dx[0] = omega;
        dx[1] = (d.kt * i - force * d.k_lead - d.b * omega) / d.j;
        dx[2] = (u - d.r * i - d.kt * omega) / d.l;
        let (kip, kic) = if ex { (5, 6) } else { (3, 4) };
        dx[kip] = c.position_ki_a_per_rad_s * e;
        dx[kic] = c.current_ki_v_per_a_s * (iref - i);
        if ex {
            let e = &self.p.existing;
            let (_, _, m) = self
                .act
                .ex_forces(self.act.diaphragm_model(), theta, phi, 0.0);
            dx[3] = phid;
            dx[4] = (m - e.lever_damping_nm_s_per_rad * phid) / e.lever_inertia_kg_m2;
        }
        dx
    }
}

/// Linearise the closed loop at the equilibrium (theta, phi) and return its eigenvalues.
pub fn linearise(act: &Actuator, theta: f64, phi: f64) -> EquilibriumPoint {
    let p = act.params();
    let d = &act.drive;
    let ex = act.variant() == Variant::ExistingProduction;
    let force = act.nut_force_at(theta, phi);
    let i0 = force * d.k_lead / d.kt;
    let x0 = if ex {
        DVector::from_vec(vec![theta, 0.0, i0, phi, 0.0, i0, d.r * i0])
    } else {
        DVector::from_vec(vec![theta, 0.0, i0, i0, d.r * i0])
    };
    let lp = Loop {
        act,
        p,
        theta_ref: theta,
    };
    let n = x0.len();
    let scale: Vec<f64> = if ex {
        vec![1e-4, 1e-2, 1e-4, 1e-7, 1e-5, 1e-4, 1e-4]
    } else {
        vec![1e-4, 1e-2, 1e-4, 1e-4, 1e-4]
    };
    let mut jac = DMatrix::zeros(n, n);
    for k in 0..n {
        let mut xp = x0.clone();
        let mut xm = x0.clone();
        xp[k] += scale[k];
        xm[k] -= scale[k];
        let col = (lp.f(&xp) - lp.f(&xm)) / (2.0 * scale[k]);
        jac.set_column(k, &col);
    }
    let eig: Vec<Complex<f64>> = jac.complex_eigenvalues().iter().copied().collect();
    let max_real = eig.iter().map(|c| c.re).fold(f64::NEG_INFINITY, f64::max);
    let s = if ex {
        phi * act.ex_arms(theta).1
    } else {
        act.fa_piston_travel(theta)
    };
    EquilibriumPoint {
        motor_angle_rad: theta,
        lever_angle_rad: phi,
        piston_mm: s * 1e3,
        normal_force_n: act.diaphragm_model().normal_force(s),
        eigenvalues: eig,
        max_real,
    }
}

/// Equilibria along the travel (motor angle 0.5..48 rad; for the existing actuator every
/// lever equilibrium at each roller position), linearised.
pub fn scan(p: &ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> Vec<EquilibriumPoint> {
    let act = Actuator::new(p.clone(), variant, diaphragm);
    let mut out = Vec::new();
    for k in 1..=96 {
        let theta = 0.5 * k as f64;
        match variant {
            Variant::ExistingProduction => {
                for phi in act.ex_equilibria(act.diaphragm_model(), theta) {
                    if phi > 0.0 {
                        out.push(linearise(&act, theta, phi));
                    }
                }
            }
            _ => out.push(linearise(&act, theta, 0.0)),
        }
    }
    out
}

/// Force ranges (N) where the scanned equilibria are stable, merged into intervals.
pub fn stable_force_ranges(points: &[EquilibriumPoint]) -> Vec<(f64, f64)> {
    let mut pts: Vec<&EquilibriumPoint> =
        points.iter().filter(|e| e.normal_force_n > 0.0).collect();
    pts.sort_by(|a, b| a.piston_mm.total_cmp(&b.piston_mm));
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<(f64, f64)> = None;
    for e in pts {
        if e.stable() {
            open = Some(match open {
                Some((a, _)) => (a, e.normal_force_n),
                None => (e.normal_force_n, e.normal_force_n),
            });
        } else if let Some(r) = open.take() {
            out.push(r);
        }
    }
    if let Some(r) = open {
        out.push(r);
    }
    out
}
