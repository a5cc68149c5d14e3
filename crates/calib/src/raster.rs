//! Float images for the board detectors: Gaussian smoothing, bilinear samples, box means.

use image::GrayImage;

/// A row-major float image.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Raster {
    pub w: usize,
    pub h: usize,
    pub v: Vec<f32>,
}

impl Raster {
    pub fn of(image: &GrayImage) -> Self {
        Self {
            w: image.width() as usize,
            h: image.height() as usize,
            v: image.as_raw().iter().map(|&p| p as f32).collect(),
        }
    }

    pub fn zeros(w: usize, h: usize) -> Self {
        Self { w, h, v: vec![0.0; w * h] }
    }

    #[inline]
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.v[y * self.w + x]
    }

    /// The value at a clamped integer position.
    #[inline]
    pub fn clamped(&self, x: i64, y: i64) -> f32 {
        let x = x.clamp(0, self.w as i64 - 1) as usize;
        let y = y.clamp(0, self.h as i64 - 1) as usize;
        self.at(x, y)
    }

    /// Bilinear sample (pixel centres at integers; borders clamped).
    pub fn sample(&self, x: f64, y: f64) -> f32 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (xi, yi) = (x0 as i64, y0 as i64);
        let a = self.clamped(xi, yi);
        let b = self.clamped(xi + 1, yi);
        let c = self.clamped(xi, yi + 1);
        let d = self.clamped(xi + 1, yi + 1);
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }

    /// Separable Gaussian smoothing (±3σ taps, borders clamped).
    pub fn gaussian(&self, sigma: f64) -> Self {
        if sigma <= 0.0 {
            return self.clone();
        }
        let r = (3.0 * sigma).ceil() as i64;
        let mut k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
        let s: f32 = k.iter().sum();
        k.iter_mut().for_each(|v| *v /= s);
        let mut tmp = Raster::zeros(self.w, self.h);
        for y in 0..self.h {
            for x in 0..self.w {
                let mut acc = 0.0;
                for (t, kv) in k.iter().enumerate() {
                    acc += kv * self.clamped(x as i64 + t as i64 - r, y as i64);
                }
                tmp.v[y * self.w + x] = acc;
            }
        }
        let mut out = Raster::zeros(self.w, self.h);
        for y in 0..self.h {
            for x in 0..self.w {
                let mut acc = 0.0;
                for (t, kv) in k.iter().enumerate() {
                    acc += kv * tmp.clamped(x as i64, y as i64 + t as i64 - r);
                }
                out.v[y * self.w + x] = acc;
            }
        }
        out
    }

    /// Central-difference gradients `(gx, gy)`.
    pub fn gradients(&self) -> (Raster, Raster) {
        let mut gx = Raster::zeros(self.w, self.h);
        let mut gy = Raster::zeros(self.w, self.h);
        for y in 0..self.h {
            for x in 0..self.w {
                let (xi, yi) = (x as i64, y as i64);
                gx.v[y * self.w + x] = 0.5 * (self.clamped(xi + 1, yi) - self.clamped(xi - 1, yi));
                gy.v[y * self.w + x] = 0.5 * (self.clamped(xi, yi + 1) - self.clamped(xi, yi - 1));
            }
        }
        (gx, gy)
    }

    /// The mean over a `(2r + 1)²` box about every pixel (box clipped at the borders).
    pub fn box_mean(&self, r: usize) -> Self {
        let (w, h) = (self.w, self.h);
        let mut integral = vec![0.0f64; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0.0f64;
            for x in 0..w {
                row += self.at(x, y) as f64;
                integral[(y + 1) * (w + 1) + x + 1] = integral[y * (w + 1) + x + 1] + row;
            }
        }
        let mut out = Raster::zeros(w, h);
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
            for x in 0..w {
                let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
                let s = integral[y1 * (w + 1) + x1] - integral[y0 * (w + 1) + x1] - integral[y1 * (w + 1) + x0]
                    + integral[y0 * (w + 1) + x0];
                out.v[y * w + x] = (s / ((y1 - y0) * (x1 - x0)) as f64) as f32;
            }
        }
        out
    }

    /// The `q`-quantile of the values (0 ≤ q ≤ 1), from a 256-bin histogram of 0–255.
    pub fn quantile(&self, q: f64) -> f32 {
        let mut hist = [0usize; 256];
        for &v in &self.v {
            hist[v.clamp(0.0, 255.0) as usize] += 1;
        }
        let target = (q * self.v.len() as f64) as usize;
        let mut acc = 0;
        for (i, c) in hist.iter().enumerate() {
            acc += c;
            if acc > target {
                return i as f32;
            }
        }
        255.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_keeps_constants_and_box_mean_averages() {
        let r = Raster { w: 5, h: 4, v: vec![7.0; 20] };
        assert!(r.gaussian(1.5).v.iter().all(|v| (v - 7.0).abs() < 1e-4));
        let ramp = Raster { w: 4, h: 1, v: vec![0.0, 1.0, 2.0, 3.0] };
        let m = ramp.box_mean(1);
        assert_eq!(m.v, vec![0.5, 1.0, 2.0, 2.5]);
        assert!((ramp.sample(1.25, 0.0) - 1.25).abs() < 1e-6);
        let (gx, _) = ramp.gradients();
        assert_eq!(gx.v[1], 1.0);
    }
}
