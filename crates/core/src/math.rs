//! Math aliases over nalgebra, in f64.
//!
//! Every binpick crate uses these names, so a `Point3` in one crate is a `Point3` in all.

pub use nalgebra;

/// The scalar type of all algorithms.
pub type Real = f64;
/// A 2-D point (pixels in images).
pub type Point2 = nalgebra::Point2<Real>;
/// A 3-D point (metres).
pub type Point3 = nalgebra::Point3<Real>;
/// A 2-D vector.
pub type Vector2 = nalgebra::Vector2<Real>;
/// A 3-D vector.
pub type Vector3 = nalgebra::Vector3<Real>;
/// A unit 3-D vector (directions, normals).
pub type UnitVector3 = nalgebra::Unit<Vector3>;
/// A 3x3 matrix.
pub type Matrix3 = nalgebra::Matrix3<Real>;
/// A 4x4 matrix.
pub type Matrix4 = nalgebra::Matrix4<Real>;
/// A rotation as a unit quaternion.
pub type UnitQuaternion = nalgebra::UnitQuaternion<Real>;
/// A rotation as a 3x3 orthonormal matrix.
pub type Rotation3 = nalgebra::Rotation3<Real>;
/// A translation.
pub type Translation3 = nalgebra::Translation3<Real>;
/// A rigid transform.
pub type Isometry3 = nalgebra::Isometry3<Real>;

/// A rigid transform between two frames.
///
/// Named `t_a_b` in code (`T_a_b` in docs): it maps coordinates given in frame `b` into frame
/// `a`, so `t_a_c = t_a_b * t_b_c` and `p_a = t_a_b * p_b`. A detected part is `t_cam_part`.
pub type Pose = Isometry3;

/// The angle `a` wrapped into [−π, π), radians.
pub fn wrap_angle(a: Real) -> Real {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The coordinate axis nearest the unit vector `a`, with `a`'s sign, when `a` lies within
/// `max_angle` (radians, under 45°) of it: CAD parts are drawn square to their axes, and an
/// axis estimated from samples or moments lands a fraction of a degree off them.
pub fn nearest_axis(a: &Vector3, max_angle: Real) -> Option<Vector3> {
    let k = a.iamax();
    (a[k].abs() >= max_angle.cos()).then(|| {
        let mut e = Vector3::zeros();
        e[k] = a[k].signum();
        e
    })
}

/// The 4x4 homogeneous matrix of a pose, as 4 rows of 4 (row-major), the JSON shape binpick uses.
pub fn pose_to_rows(pose: &Pose) -> [[Real; 4]; 4] {
    let m = pose.to_homogeneous();
    let mut rows = [[0.0; 4]; 4];
    for (r, row) in rows.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m[(r, c)];
        }
    }
    rows
}

/// The pose of a 4x4 homogeneous matrix given as 4 rows of 4.
///
/// # Errors
/// [`crate::CoreError::NonFinite`] for NaN or infinite entries, [`crate::CoreError::Degenerate`]
/// when the last row is not `0 0 0 1` or the rotation block is not orthonormal with
/// determinant +1 (each within `1e-6`).
pub fn pose_from_rows(rows: &[[Real; 4]; 4]) -> crate::error::Result<Pose> {
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err(crate::CoreError::NonFinite { what: "pose matrix" });
    }
    let tol = 1e-6;
    let last = rows[3];
    if last[0].abs() > tol || last[1].abs() > tol || last[2].abs() > tol || (last[3] - 1.0).abs() > tol {
        return Err(crate::CoreError::Degenerate {
            what: "pose matrix",
            why: format!("last row is {last:?}, expected [0, 0, 0, 1]"),
        });
    }
    let r = Matrix3::from_fn(|i, j| rows[i][j]);
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if err > tol || (det - 1.0).abs() > tol {
        return Err(crate::CoreError::Degenerate {
            what: "pose matrix",
            why: format!("rotation block is not a rotation (|RᵀR − I| = {err:.2e}, det = {det:.6})"),
        });
    }
    let rot = Rotation3::from_matrix_unchecked(r);
    // Re-orthonormalise to remove the tolerated rounding.
    let q = UnitQuaternion::from_rotation_matrix(&rot);
    Ok(Pose::from_parts(Translation3::new(rows[0][3], rows[1][3], rows[2][3]), q))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip() {
        let p = Pose::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let q = pose_from_rows(&pose_to_rows(&p)).unwrap();
        assert!((p.to_homogeneous() - q.to_homogeneous()).abs().max() < 1e-12);
    }

    #[test]
    fn rejects_non_rigid() {
        let mut rows = pose_to_rows(&Pose::identity());
        rows[0][0] = 2.0;
        assert!(pose_from_rows(&rows).is_err());
        let mut rows = pose_to_rows(&Pose::identity());
        rows[3][0] = 1.0;
        assert!(pose_from_rows(&rows).is_err());
        let mut rows = pose_to_rows(&Pose::identity());
        rows[1][3] = f64::NAN;
        assert!(pose_from_rows(&rows).is_err());
        // A reflection is orthonormal but not a rotation.
        let mut rows = pose_to_rows(&Pose::identity());
        rows[2][2] = -1.0;
        assert!(pose_from_rows(&rows).is_err());
    }
}
