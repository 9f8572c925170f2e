//! The range check of [`CrownParams`], run by the pipeline's entries before any work: every
//! number finite, lengths, sigmas and weights non-negative, the crown size window ordered.

use super::CrownParams;
use crate::error::{Error, Result};

impl CrownParams {
    /// `Err` naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        self.green.check()?;
        let (w, c, h) = (&self.watershed, &self.classify, &self.chm);
        let non_negative = [
            ("resample.work_gsd_m", self.resample.work_gsd_m),
            ("blur.sigma_m", self.blur.sigma_m),
            ("watershed.min_separation_m", w.min_separation_m),
            ("watershed.min_peak_m", w.min_peak_m),
            ("watershed.disc_factor", w.disc_factor),
            ("watershed.min_dynamic_m", w.min_dynamic_m),
            ("watershed.brightness_sigma_m", w.brightness_sigma_m),
            ("watershed.grey_weight", w.grey_weight),
            ("watershed.grey_weight_sigma_m", w.grey_weight_sigma_m),
            ("merge.min_solidity", self.merge.min_solidity),
            ("merge.max_depth_m", self.merge.max_depth_m),
            ("classify.min_diameter_m", c.min_diameter_m),
            ("classify.max_diameter_m", c.max_diameter_m),
            ("classify.max_eccentricity", c.max_eccentricity),
            ("chm.window_base_m", h.window_base_m),
            ("chm.window_slope", h.window_slope),
            ("chm.smooth_sigma_m", h.smooth_sigma_m),
            ("chm.smooth_slope", h.smooth_slope),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(None, format!("crowns.{name} must be a finite number >= 0, got {v}")));
            }
        }
        let finite = [
            ("green.threshold", f64::from(self.green.threshold)),
            ("binary.level", f64::from(self.binary.level)),
            ("watershed.brightness_m", w.brightness_m),
            ("chm.min_height_m", h.min_height_m),
        ];
        if let Some((name, v)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return Err(Error::param(None, format!("crowns.{name} must be finite, got {v}")));
        }
        if c.min_diameter_m > c.max_diameter_m {
            return Err(Error::param(
                None,
                format!(
                    "crowns.classify.min_diameter_m {} exceeds max_diameter_m {}",
                    c.min_diameter_m, c.max_diameter_m
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_pass_and_each_bad_field_is_named() {
        assert!(CrownParams::default().validate().is_ok());
        let mut p = CrownParams::default();
        p.blur.sigma_m = -1.0;
        assert!(p.validate().unwrap_err().to_string().contains("blur.sigma_m"));
        let mut p = CrownParams::default();
        p.green.threshold = f32::NAN;
        assert!(p.validate().unwrap_err().to_string().contains("green.threshold"));
        let mut p = CrownParams::default();
        (p.classify.min_diameter_m, p.classify.max_diameter_m) = (5.0, 2.0);
        assert!(p.validate().unwrap_err().to_string().contains("min_diameter_m"));
    }
}
