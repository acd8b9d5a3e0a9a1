//! Piecewise-linear lookup tables (the diaphragm characteristics and the controller's force
//! lookup table).

/// A piecewise-linear table y(x) with strictly increasing x; linear extrapolation with the end
/// segments' slopes outside the range.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    xs: Vec<f64>,
    ys: Vec<f64>,
    /// 1 / spacing when the abscissae are uniformly spaced (O(1) lookup), else 0
    inv_dx: f64,
}

impl Table {
    /// Build a table; `xs` must be strictly increasing and as long as `ys` (checked by
    /// [`crate::ActuatorParams::validate`] for the tables that come from the config).
    pub fn new(xs: Vec<f64>, ys: Vec<f64>) -> Self {
        debug_assert!(xs.len() >= 2 && xs.len() == ys.len());
        let dx = (xs[xs.len() - 1] - xs[0]) / (xs.len() - 1) as f64;
        let uniform = xs
            .iter()
            .enumerate()
            .all(|(k, &x)| (x - (xs[0] + k as f64 * dx)).abs() <= 1e-12 * dx.abs().max(1.0));
        let inv_dx = if uniform && dx > 0.0 { 1.0 / dx } else { 0.0 };
        Self { xs, ys, inv_dx }
    }

    /// The abscissae.
    pub fn xs(&self) -> &[f64] {
        &self.xs
    }

    /// The ordinates.
    pub fn ys(&self) -> &[f64] {
        &self.ys
    }

    #[inline]
    fn segment(&self, x: f64) -> usize {
        // index k of the segment [x_k, x_k+1] used for x
        let n = self.xs.len();
        if self.inv_dx > 0.0 {
            let k = ((x - self.xs[0]) * self.inv_dx).floor();
            return if k.is_nan() || k < 0.0 {
                0
            } else {
                (k as usize).min(n - 2)
            };
        }
        let k = self.xs.partition_point(|&v| v <= x);
        k.clamp(1, n - 1) - 1
    }

    /// y(x).
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        let k = self.segment(x);
        let (x0, x1, y0, y1) = (self.xs[k], self.xs[k + 1], self.ys[k], self.ys[k + 1]);
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    }

    /// dy/dx at x (of the segment containing x).
    #[inline]
    pub fn slope(&self, x: f64) -> f64 {
        let k = self.segment(x);
        (self.ys[k + 1] - self.ys[k]) / (self.xs[k + 1] - self.xs[k])
    }

    /// Inverse of a non-decreasing table: the smallest x with y(x) = y, clamped to the table's
    /// range for y outside [y_0, y_n].
    pub fn inverse(&self, y: f64) -> f64 {
        let n = self.xs.len();
        if y <= self.ys[0] {
            return self.xs[0];
        }
        for k in 0..n - 1 {
            let (y0, y1) = (self.ys[k], self.ys[k + 1]);
            if y <= y1 && y1 > y0 {
                return self.xs[k] + (self.xs[k + 1] - self.xs[k]) * (y - y0) / (y1 - y0);
            }
        }
        self.xs[n - 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_inverse_roundtrip() {
        let t = Table::new(vec![0.0, 1.0, 2.0, 3.0], vec![0.0, 0.0, 10.0, 30.0]);
        assert_eq!(t.eval(1.5), 5.0);
        assert_eq!(t.eval(4.0), 50.0);
        assert_eq!(t.slope(2.5), 20.0);
        assert_eq!(t.inverse(0.0), 0.0);
        assert!((t.inverse(20.0) - 2.5).abs() < 1e-12);
        assert_eq!(t.inverse(100.0), 3.0);
        // non-uniform table takes the search path and agrees
        let u = Table::new(vec![0.0, 1.0, 2.5, 3.0], vec![0.0, 1.0, 2.5, 3.0]);
        assert!((u.eval(2.7) - 2.7).abs() < 1e-12 && (u.eval(-1.0) + 1.0).abs() < 1e-12);
    }
}
