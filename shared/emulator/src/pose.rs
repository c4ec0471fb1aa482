//! The static pose solve: Newton's method on the body pose (position, small rotation) so the
//! contact forces balance gravity, with an analytic Jacobian and a backtracking line search.

use crate::contact::{self, ContactForce};
use crate::{Emulator, EmulatorError, GRAVITY};
use minslip_math::MAX_LEGS;
use minslip_rig::PlanarMode;
use nalgebra::{Matrix3, Matrix6, Rotation3, SVector, Vector3, Vector6};

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

impl Emulator {
    fn plane(&self, i: usize, q: &Vector3<f64>) -> minslip_math::terrain::Plane {
        self.terrain.plane_at(i, q.x, q.y)
    }

    /// Residual `[sum F + m g; sum (q_i - c) x F_i]` and its Jacobian in `(dp, dphi)`, for the
    /// pose `(p, r)`. Also returns the per-foot forces.
    fn residual(
        &self,
        p: &Vector3<f64>,
        r: &Matrix3<f64>,
        forces: &mut [ContactForce; MAX_LEGS],
        bilateral: bool,
    ) -> (Vector6<f64>, Matrix6<f64>, usize) {
        let c = p + r * self.cog_m;
        let rho_c = r * self.cog_m;
        let mut f_sum = Vector3::new(0.0, 0.0, -self.mass_kg * GRAVITY);
        let mut m_sum = Vector3::zeros();
        let mut j = Matrix6::zeros();
        let mut touching = 0;
        for i in 0..self.n {
            let rho = r * (self.hips[i] - Vector3::new(0.0, 0.0, self.length[i]));
            let q = p + rho;
            let plane = self.plane(i, &q);
            let (cf, k) = contact::force(
                &self.contact_params,
                i,
                &q,
                &plane,
                &self.contacts[i],
                bilateral,
            );
            forces[i] = cf;
            if cf.normal_n == 0.0 && k == Matrix3::zeros() {
                continue;
            }
            touching += 1;
            let f = cf.total();
            let e = rho - rho_c;
            f_sum += f;
            m_sum += (q - c).cross(&f);
            let sr = skew(&rho);
            let se = skew(&e);
            let df_dp = k;
            let df_dphi = -k * sr;
            let dm_dp = se * k;
            let dm_dphi = skew(&f) * se - se * k * sr;
            {
                let mut v = j.fixed_view_mut::<3, 3>(0, 0);
                v += df_dp;
            }
            {
                let mut v = j.fixed_view_mut::<3, 3>(0, 3);
                v += df_dphi;
            }
            {
                let mut v = j.fixed_view_mut::<3, 3>(3, 0);
                v += dm_dp;
            }
            {
                let mut v = j.fixed_view_mut::<3, 3>(3, 3);
                v += dm_dphi;
            }
        }
        let mut res = Vector6::zeros();
        res.fixed_rows_mut::<3>(0).copy_from(&f_sum);
        res.fixed_rows_mut::<3>(3).copy_from(&m_sum);
        (res, j, touching)
    }

    /// Relative size of a residual: forces and moments (about a 1 m lever) over the weight.
    fn size(&self, res: &Vector6<f64>) -> f64 {
        let w = self.mass_kg * GRAVITY;
        match self.planar {
            None => res.norm() / w,
            Some(PlanarMode::Yz) => (res[1].powi(2) + res[2].powi(2) + res[3].powi(2)).sqrt() / w,
            Some(PlanarMode::Xz) => (res[0].powi(2) + res[2].powi(2) + res[4].powi(2)).sqrt() / w,
        }
    }

    /// The pose variables in use: all six, or the three of the planar mode.
    fn vars(&self) -> &'static [usize] {
        match self.planar {
            None => &[0, 1, 2, 3, 4, 5],
            Some(PlanarMode::Yz) => &[1, 2, 3],
            Some(PlanarMode::Xz) => &[0, 2, 4],
        }
    }

    /// Step `(dp, dphi)`: Newton's (`lambda = None`), or Levenberg-Marquardt's
    /// `(J^T J + lambda diag(J^T J)) dx = -J^T r`, in the variables in use.
    fn step(
        &self,
        res: &Vector6<f64>,
        j: &Matrix6<f64>,
        lambda: Option<f64>,
    ) -> Option<Vector6<f64>> {
        let idx = self.vars();
        let k = idx.len();
        let mut a = Matrix6::<f64>::identity();
        let mut b = Vector6::<f64>::zeros();
        for (r, &ri) in idx.iter().enumerate() {
            b[r] = -res[ri];
            for (c, &ci) in idx.iter().enumerate() {
                a[(r, c)] = j[(ri, ci)];
            }
        }
        if let Some(lambda) = lambda {
            let mut jtj = a.transpose() * a;
            let jtb = a.transpose() * b;
            for d in 0..k {
                jtj[(d, d)] += lambda * jtj[(d, d)].max(1e-12);
            }
            for d in k..6 {
                jtj[(d, d)] = 1.0;
            }
            a = jtj;
            b = jtb;
        }
        let x = if k == 6 {
            a.lu().solve(&b)?
        } else {
            let a3 = a.fixed_view::<3, 3>(0, 0).into_owned();
            let b3 = SVector::<f64, 3>::new(b[0], b[1], b[2]);
            let x3: SVector<f64, 3> = a3.lu().solve(&b3)?;
            Vector6::new(x3[0], x3[1], x3[2], 0.0, 0.0, 0.0)
        };
        let mut out = Vector6::zeros();
        for (r, &ri) in idx.iter().enumerate() {
            out[ri] = x[r];
        }
        Some(out)
    }

    /// Newton iterations from `(p, r)` for the unilateral (`bilateral = false`) or the
    /// predictor (bilateral) contact model; returns the pose, its size and the iterations.
    fn newton(
        &self,
        mut p: Vector3<f64>,
        mut r: Matrix3<f64>,
        bilateral: bool,
        max_it: u32,
        forces: &mut [ContactForce; MAX_LEGS],
    ) -> (Vector3<f64>, Matrix3<f64>, f64, u32, usize) {
        let (mut res, mut jac, mut touching) = self.residual(&p, &r, forces, bilateral);
        let mut size = self.size(&res);
        let mut it = 0;
        while size > self.tolerance && it < max_it {
            it += 1;
            let Some(dx) = self.step(&res, &jac, None) else {
                if touching == 0 {
                    // Nothing touches: drop towards the ground until a foot does.
                    p.z -= 0.001;
                    (res, jac, touching) = self.residual(&p, &r, forces, bilateral);
                    size = self.size(&res);
                    continue;
                }
                break;
            };
            let try_step = |dx: &Vector6<f64>,
                            alpha: f64,
                            forces: &mut [ContactForce; MAX_LEGS]| {
                let np = p + Vector3::new(dx[0], dx[1], dx[2]) * alpha;
                let nr = Rotation3::new(Vector3::new(dx[3], dx[4], dx[5]) * alpha).into_inner() * r;
                let (nres, njac, nt) = self.residual(&np, &nr, forces, bilateral);
                (np, nr, nres, njac, nt, self.size(&nres))
            };
            // Backtracking line search on the residual size ...
            let mut next = None;
            let mut alpha = 1.0;
            for _ in 0..8 {
                let cand = try_step(&dx, alpha, forces);
                if cand.5 < size {
                    next = Some(cand);
                    break;
                }
                alpha *= 0.5;
            }
            // ... else Levenberg-Marquardt steps of growing damping (the contact model is only
            // piecewise smooth: stick/slide and lift-off switch the Jacobian).
            if next.is_none() {
                let mut lambda = 1e-6;
                for _ in 0..12 {
                    if let Some(dx) = self.step(&res, &jac, Some(lambda)) {
                        let cand = try_step(&dx, 1.0, forces);
                        if cand.5 < size {
                            next = Some(cand);
                            break;
                        }
                    }
                    lambda *= 10.0;
                }
            }
            let Some(cand) = next else { break };
            (p, r, res, jac, touching, size) = cand;
        }
        (p, r, size, it, touching)
    }

    /// Finds the static pose from the current one; returns (iterations, relative residual).
    /// A predictor keeps the previous contact set (bilateral springs), then the corrector
    /// solves the true unilateral, frictional model from there.
    pub(crate) fn solve_pose(&mut self) -> Result<(u32, f64), EmulatorError> {
        let mut forces = [ContactForce::default(); MAX_LEGS];
        let (p0, r0) = (self.position, self.rotation);
        let any_anchor = self.contacts[..self.n].iter().any(|c| c.anchor.is_some());
        let (p1, r1, _, it1, _) = if any_anchor {
            self.newton(p0, r0, true, self.max_iterations, &mut forces)
        } else {
            (p0, r0, 0.0, 0, 0)
        };
        let (p, r, size, it2, touching) =
            self.newton(p1, r1, false, self.max_iterations, &mut forces);
        let mut rot = Rotation3::from_matrix_unchecked(r);
        rot.renormalize();
        self.position = p;
        self.rotation = rot.into_inner();
        for i in 0..self.n {
            self.contacts[i].force = forces[i];
        }
        let it = it1 + it2;
        if size > self.tolerance {
            if touching < 2 {
                return Err(EmulatorError::Unsupported { contacts: touching });
            }
            return Err(EmulatorError::NotConverged {
                iterations: it,
                residual: size,
            });
        }
        Ok((it, size))
    }

    /// Sets an anchor for every penetrating foot that has none (touch-down).
    pub(crate) fn touch_down(&mut self) {
        for i in 0..self.n {
            if self.contacts[i].anchor.is_none() {
                let q = self.foot(i);
                let plane = self.plane(i, &q);
                let depth = plane.normal.dot(&(plane.point - q));
                if depth > 0.0 {
                    self.contacts[i].anchor = Some(q + depth * plane.normal);
                    self.contacts[i].origin = self.contacts[i].anchor;
                }
            }
        }
    }

    /// Return mapping for every foot after a solved pose.
    pub(crate) fn update_anchors(&mut self) {
        for i in 0..self.n {
            let q = self.foot(i);
            let plane = self.plane(i, &q);
            contact::return_map(&self.contact_params, i, &q, &plane, &mut self.contacts[i]);
        }
    }
}
