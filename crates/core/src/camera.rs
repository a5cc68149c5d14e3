//! Pinhole camera intrinsics with Brown–Conrady lens distortion.
//!
//! Conventions (OpenCV's): camera frame x right, y down, z forward; pixel centres at integer
//! coordinates, so the top-left pixel covers `[-0.5, 0.5)²`; the distortion model acts on
//! normalised coordinates `(x/z, y/z)` with OpenCV's order of coefficients `k1, k2, p1, p2, k3`.
//! A depth is the z coordinate of the point (what depth sensors report), not the ray length.
//!
//! Undistortion has no closed form; [`BrownConrady::undistort`] runs Newton's method on the
//! 2x2 Jacobian of the forward model, which converges in a handful of steps wherever the model
//! is invertible (OpenCV's fixed-point iteration needs more steps and can stall on strong
//! barrel distortion).

use crate::error::{CoreError, Result};
use crate::math::{Matrix3, Point2, Point3, Real};

/// Brown–Conrady radial (k1, k2, k3) and tangential (p1, p2) lens distortion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BrownConrady {
    /// First radial coefficient.
    pub k1: Real,
    /// Second radial coefficient.
    pub k2: Real,
    /// First tangential coefficient.
    pub p1: Real,
    /// Second tangential coefficient.
    pub p2: Real,
    /// Third radial coefficient.
    pub k3: Real,
}

impl BrownConrady {
    /// Whether every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0 && self.p1 == 0.0 && self.p2 == 0.0 && self.k3 == 0.0
    }

    /// Distorts ideal normalised coordinates (x/z, y/z) into distorted normalised coordinates.
    pub fn distort(&self, p: &Point2) -> Point2 {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Point2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The Jacobian of [`Self::distort`] at `p`, row-major `[[dxd/dx, dxd/dy], [dyd/dx, dyd/dy]]`.
    fn jacobian(&self, p: &Point2) -> [[Real; 2]; 2] {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r2)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let dxx = radial + x * dr * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxy = x * dr * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dyx = y * dr * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dyy = radial + y * dr * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        [[dxx, dxy], [dyx, dyy]]
    }

    /// Inverts [`Self::distort`] by Newton's method.
    ///
    /// Returns `None` when the iteration does not converge to `1e-9` within 50 steps, which
    /// happens only outside the region where the model is invertible.
    pub fn undistort(&self, distorted: &Point2) -> Option<Point2> {
        if self.is_zero() {
            return Some(*distorted);
        }
        let mut p = *distorted;
        for _ in 0..50 {
            let f = self.distort(&p) - distorted;
            if f.x.abs() < 1e-15 && f.y.abs() < 1e-15 {
                return Some(p);
            }
            let j = self.jacobian(&p);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !det.is_finite() || det.abs() < 1e-300 {
                return None;
            }
            let dx = (j[1][1] * f.x - j[0][1] * f.y) / det;
            let dy = (-j[1][0] * f.x + j[0][0] * f.y) / det;
            p.x -= dx;
            p.y -= dy;
            if !p.x.is_finite() || !p.y.is_finite() {
                return None;
            }
        }
        let f = self.distort(&p) - distorted;
        (f.x.abs() < 1e-9 && f.y.abs() < 1e-9).then_some(p)
    }
}

/// Intrinsic calibration of a pinhole camera, with optional lens distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraIntrinsics {
    /// Focal length along x, pixels.
    pub fx: Real,
    /// Focal length along y, pixels.
    pub fy: Real,
    /// Principal point x, pixels.
    pub cx: Real,
    /// Principal point y, pixels.
    pub cy: Real,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Lens distortion; `None` for an ideal pinhole.
    pub distortion: Option<BrownConrady>,
}

impl CameraIntrinsics {
    /// An ideal pinhole camera, validated.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for a non-finite or non-positive focal length, a
    /// non-finite principal point or a zero image size.
    pub fn new(fx: Real, fy: Real, cx: Real, cy: Real, width: u32, height: u32) -> Result<Self> {
        let cam = Self { fx, fy, cx, cy, width, height, distortion: None };
        cam.validate()?;
        Ok(cam)
    }

    /// The same camera with lens distortion (`None` or all-zero coefficients: none).
    pub fn with_distortion(mut self, distortion: Option<BrownConrady>) -> Self {
        self.distortion = distortion.filter(|d| !d.is_zero());
        self
    }

    /// Checks that every parameter is finite and in range.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] naming the first bad parameter.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::InvalidParameter {
                    name,
                    value: v,
                    reason: "focal length must be finite and > 0",
                });
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(CoreError::InvalidParameter { name, value: v, reason: "principal point must be finite" });
            }
        }
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 {
                return Err(CoreError::InvalidParameter { name, value: 0.0, reason: "image size must be > 0" });
            }
        }
        if let Some(d) = &self.distortion {
            for (name, v) in [("k1", d.k1), ("k2", d.k2), ("p1", d.p1), ("p2", d.p2), ("k3", d.k3)] {
                if !v.is_finite() {
                    return Err(CoreError::InvalidParameter {
                        name,
                        value: v,
                        reason: "distortion coefficient must be finite",
                    });
                }
            }
        }
        Ok(())
    }

    /// The 3x3 camera matrix K.
    pub fn k_matrix(&self) -> Matrix3 {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Whether a pixel position lies on the image (pixel centres at integers).
    pub fn contains(&self, pixel: &Point2) -> bool {
        pixel.x >= -0.5 && pixel.y >= -0.5 && pixel.x < self.width as Real - 0.5 && pixel.y < self.height as Real - 0.5
    }

    /// Projects a point in the camera frame to a pixel, through the lens distortion.
    ///
    /// Returns `None` for points at or behind the camera plane (z ≤ 0). The pixel may lie
    /// outside the image; check with [`Self::contains`].
    pub fn project(&self, p: &Point3) -> Option<Point2> {
        if !(p.z > 0.0) {
            return None;
        }
        Some(self.normalized_to_pixel(&Point2::new(p.x / p.z, p.y / p.z)))
    }

    /// Back-projects a pixel with a depth (the point's z, metres) into the camera frame,
    /// removing the lens distortion.
    ///
    /// Returns `None` where the distortion cannot be inverted at that pixel.
    pub fn unproject(&self, pixel: &Point2, depth: Real) -> Option<Point3> {
        let n = self.pixel_to_normalized(pixel)?;
        Some(Point3::new(n.x * depth, n.y * depth, depth))
    }

    /// Ideal (undistorted) normalised coordinates of the ray through a pixel.
    pub fn pixel_to_normalized(&self, pixel: &Point2) -> Option<Point2> {
        let d = Point2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        match &self.distortion {
            None => Some(d),
            Some(dist) => dist.undistort(&d),
        }
    }

    /// The pixel of ideal normalised coordinates, through the lens distortion.
    pub fn normalized_to_pixel(&self, n: &Point2) -> Point2 {
        let d = match &self.distortion {
            None => *n,
            Some(dist) => dist.distort(n),
        };
        Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// Where an ideal-pinhole pixel lands once the lens distortion is applied.
    pub fn distort_pixel(&self, ideal: &Point2) -> Point2 {
        let n = Point2::new((ideal.x - self.cx) / self.fx, (ideal.y - self.cy) / self.fy);
        self.normalized_to_pixel(&n)
    }

    /// The ideal-pinhole pixel of a distorted pixel (iterative; `None` if it does not converge).
    pub fn undistort_pixel(&self, distorted: &Point2) -> Option<Point2> {
        let n = self.pixel_to_normalized(distorted)?;
        Some(Point2::new(self.fx * n.x + self.cx, self.fy * n.y + self.cy))
    }

    /// The same camera without its lens distortion.
    pub fn pinhole(&self) -> Self {
        Self { distortion: None, ..*self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cam() -> CameraIntrinsics {
        CameraIntrinsics::new(1100.0, 1090.0, 515.5, 385.5, 1032, 772).unwrap()
    }

    fn distorted_cam() -> CameraIntrinsics {
        cam().with_distortion(Some(BrownConrady { k1: -0.28, k2: 0.09, p1: 0.0012, p2: -0.0007, k3: -0.01 }))
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(CameraIntrinsics::new(0.0, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(CameraIntrinsics::new(1.0, f64::NAN, 0.0, 0.0, 10, 10).is_err());
        assert!(CameraIntrinsics::new(1.0, 1.0, f64::INFINITY, 0.0, 10, 10).is_err());
        assert!(CameraIntrinsics::new(1.0, 1.0, 0.0, 0.0, 0, 10).is_err());
    }

    #[test]
    fn principal_point_projects_to_centre() {
        let c = cam();
        let p = c.project(&Point3::new(0.0, 0.0, 2.0)).unwrap();
        assert_eq!((p.x, p.y), (515.5, 385.5));
        assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(c.project(&Point3::new(1.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn distortion_matches_hand_computation() {
        let d = BrownConrady { k1: 0.1, k2: 0.01, p1: 0.001, p2: 0.002, k3: 0.001 };
        let (x, y) = (0.3_f64, -0.2_f64);
        let r2 = x * x + y * y;
        let rad = 1.0 + 0.1 * r2 + 0.01 * r2 * r2 + 0.001 * r2 * r2 * r2;
        let xd = x * rad + 2.0 * 0.001 * x * y + 0.002 * (r2 + 2.0 * x * x);
        let yd = y * rad + 0.001 * (r2 + 2.0 * y * y) + 2.0 * 0.002 * x * y;
        let p = d.distort(&Point2::new(x, y));
        assert!((p.x - xd).abs() < 1e-15 && (p.y - yd).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn project_unproject_round_trip(u in -0.4f64..1031.4, v in -0.4f64..771.4, z in 0.05f64..10.0) {
            for c in [cam(), distorted_cam()] {
                let px = Point2::new(u, v);
                let p = c.unproject(&px, z).unwrap();
                prop_assert!((p.z - z).abs() < 1e-12);
                let back = c.project(&p).unwrap();
                prop_assert!((back - px).norm() < 1e-9, "{:?} -> {:?}", px, back);
            }
        }

        #[test]
        fn undistort_inverts_distort(x in -0.5f64..0.5, y in -0.4f64..0.4) {
            let c = distorted_cam();
            let d = c.distortion.unwrap();
            let n = Point2::new(x, y);
            let back = d.undistort(&d.distort(&n)).unwrap();
            prop_assert!((back - n).norm() < 1e-10);
            let ideal = Point2::new(515.5 + 1100.0 * x, 385.5 + 1090.0 * y);
            let back = c.undistort_pixel(&c.distort_pixel(&ideal)).unwrap();
            prop_assert!((back - ideal).norm() < 1e-8);
        }
    }
}
