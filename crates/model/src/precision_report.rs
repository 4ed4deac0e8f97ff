//! The text of a precision comparison (what `ncasense int8-report` prints under its heading):
//! error statistics of the f32 and the int8 model, the gap between their estimates, and the
//! change of the mean error against the 0.5 mm target.

use ncasense_agent::Variant;

use crate::precision::{DistanceStats, PrecisionComparison};

/// How much worse (mm) the int8 model's mean error may be than the f32 model's.
pub const INT8_TARGET_MM: f64 = 0.5;

/// The unit of a variant's estimates: `mm` (absolute) or `tiles` (relative).
pub fn distance_unit(variant: Variant) -> &'static str {
    match variant {
        Variant::Absolute => "mm",
        Variant::Relative => "tiles",
    }
}

/// One indented line: `name`, then mean, median, sd and max in `unit`.
pub fn stats_line(name: &str, s: &DistanceStats, unit: &str) -> String {
    format!(
        "  {name:<26} mean {:>8.3} {unit}  median {:>8.3}  sd {:>8.3}  max {:>8.3}\n",
        s.mean, s.median, s.sd, s.max
    )
}

impl PrecisionComparison {
    /// The comparison as text lines in `unit` (see [`distance_unit`]): both models' errors
    /// when the samples had centres, the estimate gap, and the mean error's change (judged
    /// against [`INT8_TARGET_MM`] when the unit is mm).
    pub fn to_text(&self, unit: &str) -> String {
        let mut s = String::new();
        if let (Some(ef), Some(ei)) = (&self.f32_error, &self.int8_error) {
            s.push_str(&stats_line("f32 error", ef, unit));
            s.push_str(&stats_line("int8 error", ei, unit));
        }
        s.push_str(&stats_line("f32 vs int8 estimate gap", &self.estimate_gap, unit));
        if let Some(d) = self.mean_error_increase() {
            let verdict = match (unit == "mm", d < INT8_TARGET_MM) {
                (false, _) => "",
                (true, true) => " (target: under 0.5 mm worse: met)",
                (true, false) => " (target: under 0.5 mm worse: NOT met)",
            };
            s.push_str(&format!("  int8 mean error - f32 mean error: {d:+.3} {unit}{verdict}\n"));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(mean: f64) -> DistanceStats {
        DistanceStats { mean, median: mean, sd: 0.5, max: 2.0 * mean }
    }

    #[test]
    fn the_verdict_follows_the_mean_error_change() {
        let met = PrecisionComparison {
            samples: 10,
            scored: 10,
            f32_error: Some(stats(4.0)),
            int8_error: Some(stats(4.2)),
            estimate_gap: stats(0.3),
        };
        let text = met.to_text("mm");
        assert_eq!(text.lines().count(), 4, "{text}");
        assert!(text.starts_with("  f32 error                  mean    4.000 mm  median    4.000"), "{text}");
        assert!(text.ends_with("+0.200 mm (target: under 0.5 mm worse: met)\n"), "{text}");
        let missed = PrecisionComparison { int8_error: Some(stats(5.0)), ..met.clone() };
        assert!(missed.to_text("mm").contains("NOT met"));
        assert!(!met.to_text("tiles").contains("target"));
        let unscored = PrecisionComparison { scored: 0, f32_error: None, int8_error: None, ..met };
        assert_eq!(unscored.to_text("mm").lines().count(), 1);
        assert_eq!((distance_unit(Variant::Absolute), distance_unit(Variant::Relative)), ("mm", "tiles"));
    }
}
