//! A rigid transform (rotation matrix + translation), the one pose type of the kinematics.

use nalgebra::{Matrix3, Matrix4, Vector3};

/// A rigid transform `x ↦ R·x + t` (metres). Rotation stored as a 3×3 matrix: composing
/// DH link transforms this way is cheaper than quaternions and exact to rounding.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub rot: Matrix3<f64>,
    pub pos: Vector3<f64>,
}

impl Default for Frame {
    fn default() -> Self {
        Self::identity()
    }
}

impl Frame {
    /// The identity transform.
    pub fn identity() -> Self {
        Frame { rot: Matrix3::identity(), pos: Vector3::zeros() }
    }

    /// A pure translation.
    pub fn translation(x: f64, y: f64, z: f64) -> Self {
        Frame { rot: Matrix3::identity(), pos: Vector3::new(x, y, z) }
    }

    /// `self ∘ other`: first `other`, then `self`.
    #[inline(always)]
    pub fn mul(&self, other: &Frame) -> Frame {
        Frame { rot: self.rot * other.rot, pos: self.rot * other.pos + self.pos }
    }

    /// Applies the transform to a point.
    #[inline(always)]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.pos
    }

    /// The homogeneous 4×4 matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.pos);
        m
    }

    /// Writes the homogeneous matrix row-major into `out` (16 values).
    pub fn write_row_major(&self, out: &mut [f64]) {
        for r in 0..3 {
            for c in 0..3 {
                out[4 * r + c] = self.rot[(r, c)];
            }
            out[4 * r + 3] = self.pos[r];
        }
        out[12..16].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
    }

    /// Reads a row-major homogeneous matrix; checks that the bottom row is (0,0,0,1) and
    /// the rotation orthonormal with determinant +1 (both to 1e-9).
    pub fn from_row_major(what: &str, m: &[f64]) -> crate::Result<Frame> {
        Self::from_row_major_within(what, m, 1e-9)
    }

    /// [`Frame::from_row_major`] with the tolerance `tol` (largest entry of RᵀR − I, and of
    /// the bottom row's difference from (0,0,0,1): a matrix computed in floating point, an
    /// inverse say, is off by rounding there), e.g. the looser one of user-given target poses.
    pub fn from_row_major_within(what: &str, m: &[f64], tol: f64) -> crate::Result<Frame> {
        if m.len() != 16 {
            return Err(crate::Error::shape(what, "(4, 4)", format!("{} values", m.len())));
        }
        crate::error::ensure_finite(what, m)?;
        let bottom = [m[12], m[13], m[14], m[15]];
        let off = bottom.iter().zip([0.0, 0.0, 0.0, 1.0]).fold(0.0f64, |a, (b, w)| a.max((b - w).abs()));
        if off > tol {
            return Err(crate::Error::invalid(
                what,
                format!("bottom row must be [0, 0, 0, 1] (within {tol:.0e}), got {bottom:?}"),
            ));
        }
        let rot = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
        Self::check_rotation(what, &rot, tol)?;
        Ok(Frame { rot, pos: Vector3::new(m[3], m[7], m[11]) })
    }

    /// Checks that `rot` is a proper rotation: orthonormal within `tol` (largest entry of
    /// RᵀR − I) with determinant +1; `what` names it in the error.
    pub fn check_rotation(what: &str, rot: &Matrix3<f64>, tol: f64) -> crate::Result<()> {
        let err = (rot.transpose() * rot - Matrix3::identity()).abs().max();
        let det = rot.determinant();
        if err > tol || err.is_nan() {
            return Err(crate::Error::invalid(
                what,
                format!("rotation block is not a proper rotation (orthonormal within {tol:.0e}, det +1; off by {err:.2e})"),
            ));
        }
        if det < 0.0 {
            return Err(crate::Error::invalid(
                what,
                format!("rotation block is a reflection (determinant {det:.6}, a rotation's is +1)"),
            ));
        }
        Ok(())
    }
}
