//! Point clouds, with optional normals and optional pixel provenance.
//!
//! A [`PointCloud`] may carry normals and, when it came from a depth image, the pixel of each
//! point (an *organised* cloud: neighbours in the image are neighbours on the surface, which
//! normal estimation and edge detection exploit). Algorithms that need normals take an
//! [`OrientedCloud`], which cannot be built without one unit normal per point — the
//! precondition lives in the type rather than in a runtime check at every use.

use crate::error::{CoreError, Result};
use crate::math::{Point3, Real, Vector3};

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest corner.
    pub min: Point3,
    /// Largest corner.
    pub max: Point3,
}

impl Aabb {
    /// The bounding box of points; `None` when there are none.
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a Point3>) -> Option<Self> {
        let mut it = points.into_iter();
        let first = *it.next()?;
        let mut b = Aabb { min: first, max: first };
        for p in it {
            b.min = b.min.inf(p);
            b.max = b.max.sup(p);
        }
        Some(b)
    }

    /// The box's size along each axis.
    pub fn extent(&self) -> Vector3 {
        self.max - self.min
    }

    /// The length of the box's diagonal.
    pub fn diagonal(&self) -> Real {
        self.extent().norm()
    }

    /// The box's centre.
    pub fn center(&self) -> Point3 {
        nalgebra::center(&self.min, &self.max)
    }

    /// Whether a point lies inside or on the box.
    pub fn contains(&self, p: &Point3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }

    /// The largest distance between any point of `self` and any point of `other`.
    pub fn max_distance_squared(&self, other: &Aabb) -> Real {
        (0..3)
            .map(|i| {
                let d = (self.max[i] - other.min[i]).abs().max((other.max[i] - self.min[i]).abs());
                d * d
            })
            .sum()
    }
}

/// Where the points of an organised cloud sit in the image they came from.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelGrid {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// For each point, its pixel as `v * width + u`.
    pub index: Vec<u32>,
}

impl PixelGrid {
    /// The pixel `(u, v)` of point `i`.
    pub fn pixel(&self, i: usize) -> (u32, u32) {
        let idx = self.index[i];
        (idx % self.width, idx / self.width)
    }
}

/// A set of 3-D points, metres, with optional unit normals and pixel provenance.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    points: Vec<Point3>,
    normals: Option<Vec<Vector3>>,
    grid: Option<PixelGrid>,
}

impl PointCloud {
    /// A cloud of bare points.
    pub fn new(points: Vec<Point3>) -> Self {
        Self { points, normals: None, grid: None }
    }

    /// Attaches one normal per point (normalised here; zero normals are rejected).
    ///
    /// # Errors
    /// [`CoreError::LengthMismatch`] when the counts differ, [`CoreError::NonFinite`] or
    /// [`CoreError::Degenerate`] for a NaN or zero normal.
    pub fn with_normals(mut self, mut normals: Vec<Vector3>) -> Result<Self> {
        if normals.len() != self.points.len() {
            return Err(CoreError::LengthMismatch {
                what: "cloud normals",
                left: self.points.len(),
                right: normals.len(),
            });
        }
        for (i, n) in normals.iter_mut().enumerate() {
            let len = n.norm();
            if !len.is_finite() {
                return Err(CoreError::NonFinite { what: "cloud normal" });
            }
            if len < 1e-12 {
                return Err(CoreError::Degenerate {
                    what: "cloud normals",
                    why: format!("normal {i} has zero length"),
                });
            }
            *n /= len;
        }
        self.normals = Some(normals);
        Ok(self)
    }

    /// Attaches the pixel of each point in a `width` x `height` image.
    ///
    /// # Errors
    /// [`CoreError::LengthMismatch`] when the counts differ, [`CoreError::InvalidParameter`]
    /// for an index outside the image.
    pub fn with_pixels(mut self, width: u32, height: u32, index: Vec<u32>) -> Result<Self> {
        if index.len() != self.points.len() {
            return Err(CoreError::LengthMismatch {
                what: "cloud pixels",
                left: self.points.len(),
                right: index.len(),
            });
        }
        let n = width as u64 * height as u64;
        if let Some(&bad) = index.iter().find(|&&i| i as u64 >= n) {
            return Err(CoreError::InvalidParameter {
                name: "pixel index",
                value: bad as f64,
                reason: "outside the image",
            });
        }
        self.grid = Some(PixelGrid { width, height, index });
        Ok(self)
    }

    /// Assembles a cloud from parts already known to be consistent (crate-internal fast path).
    pub(crate) fn from_parts_unchecked(
        points: Vec<Point3>,
        normals: Option<Vec<Vector3>>,
        grid: Option<PixelGrid>,
    ) -> Self {
        Self { points, normals, grid }
    }

    /// The points.
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    /// The unit normals, if the cloud has them.
    pub fn normals(&self) -> Option<&[Vector3]> {
        self.normals.as_deref()
    }

    /// The pixel grid, if the cloud is organised.
    pub fn grid(&self) -> Option<&PixelGrid> {
        self.grid.as_ref()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The bounding box; `None` for an empty cloud.
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(&self.points)
    }

    /// The cloud as an [`OrientedCloud`].
    ///
    /// # Errors
    /// [`CoreError::Degenerate`] when the cloud has no normals.
    pub fn into_oriented(self) -> Result<OrientedCloud> {
        if self.normals.is_none() {
            return Err(CoreError::Degenerate { what: "oriented cloud", why: "the cloud has no normals".into() });
        }
        Ok(OrientedCloud(self))
    }

    /// Takes the cloud apart, returning its buffers (for reuse).
    pub fn into_parts(self) -> (Vec<Point3>, Option<Vec<Vector3>>, Option<PixelGrid>) {
        (self.points, self.normals, self.grid)
    }
}

/// A point cloud with one unit normal per point.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OrientedCloud(PointCloud);

impl OrientedCloud {
    /// An oriented cloud from points and normals (normalised here).
    ///
    /// # Errors
    /// As [`PointCloud::with_normals`].
    pub fn new(points: Vec<Point3>, normals: Vec<Vector3>) -> Result<Self> {
        PointCloud::new(points).with_normals(normals)?.into_oriented()
    }

    /// Builds from parts known to be consistent and unit length (crate-internal fast path).
    pub(crate) fn from_parts_unchecked(points: Vec<Point3>, normals: Vec<Vector3>, grid: Option<PixelGrid>) -> Self {
        debug_assert_eq!(points.len(), normals.len());
        Self(PointCloud::from_parts_unchecked(points, Some(normals), grid))
    }

    /// The points.
    pub fn points(&self) -> &[Point3] {
        self.0.points()
    }

    /// The unit normals, one per point.
    pub fn normals(&self) -> &[Vector3] {
        self.0.normals.as_deref().unwrap_or(&[])
    }

    /// The pixel grid, if the cloud is organised.
    pub fn grid(&self) -> Option<&PixelGrid> {
        self.0.grid()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The cloud with its normals as a plain [`PointCloud`].
    pub fn as_cloud(&self) -> &PointCloud {
        &self.0
    }

    /// Gives back the plain [`PointCloud`].
    pub fn into_cloud(self) -> PointCloud {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_are_checked_and_normalised() {
        let pts = vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)];
        assert!(PointCloud::new(pts.clone()).with_normals(vec![Vector3::z()]).is_err());
        assert!(PointCloud::new(pts.clone()).with_normals(vec![Vector3::z(), Vector3::zeros()]).is_err());
        let c = OrientedCloud::new(pts.clone(), vec![Vector3::new(0.0, 0.0, 2.0), Vector3::x()]).unwrap();
        assert_eq!(c.normals()[0], Vector3::z());
        assert!(PointCloud::new(pts).into_oriented().is_err());
    }

    #[test]
    fn bounds_and_pixels() {
        let pts = vec![Point3::new(1.0, -2.0, 3.0), Point3::new(-1.0, 2.0, 0.5)];
        let c = PointCloud::new(pts).with_pixels(4, 3, vec![0, 11]).unwrap();
        let b = c.bounds().unwrap();
        assert_eq!(b.min, Point3::new(-1.0, -2.0, 0.5));
        assert_eq!(b.max, Point3::new(1.0, 2.0, 3.0));
        assert_eq!(c.grid().unwrap().pixel(1), (3, 2));
        assert!(PointCloud::new(vec![Point3::origin()]).with_pixels(4, 3, vec![12]).is_err());
        assert!(PointCloud::default().bounds().is_none());
    }
}
