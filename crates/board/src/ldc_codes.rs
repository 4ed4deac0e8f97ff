//! The LDC1614's view of a coil: the LC tank's resonance frequency, the 28-bit conversion
//! result (`code = f_sensor * 2^28 / f_ref`, FIN_SEL = 1) and the four error flags that share
//! the DATA_MSB register (SPEC §7).
//!
//! The twin's tank: L about 18 µH (a 30 mm two-layer PCB spiral), C = 100 pF, so
//! f ≈ 3.75 MHz, inside the LDC1614's 1–10 MHz single-ended range; f_ref = 40 MHz (the
//! chip's internal oscillator, 43.4 MHz nominal, is replaced on the paper's board by a
//! 40 MHz crystal, a common choice). The idle code is then about 25.2 million of the
//! 268 million a 28-bit result can hold.

use serde::{Deserialize, Serialize};

/// Largest 28-bit conversion result.
pub const CODE_MAX: u32 = (1 << 28) - 1;
/// 2^28 as a float.
pub const CODE_SCALE: f64 = (1u64 << 28) as f64;

/// Error flag: conversion under-range (ERR_UR, DATA_MSB bit 15).
pub const FLAG_UNDER_RANGE: u8 = 0x8;
/// Error flag: conversion over-range (ERR_OR, bit 14); the twin also raises it for any code
/// that does not fit 28 bits.
pub const FLAG_OVER_RANGE: u8 = 0x4;
/// Error flag: watchdog timeout, no oscillation (ERR_WD, bit 13).
pub const FLAG_WATCHDOG: u8 = 0x2;
/// Error flag: amplitude error (ERR_AE, bit 12).
pub const FLAG_AMPLITUDE: u8 = 0x1;

/// One channel's conversion: the 28-bit code and its error flags (bits as `FLAG_*`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LdcReading {
    /// 28-bit conversion result.
    pub code: u32,
    /// Error flags (`FLAG_*` bits, 0 when clean).
    pub flags: u8,
}

/// Resonance frequency of an LC tank, Hz: `f = 1 / (2 pi sqrt(L C))` (L in H, C in F).
pub fn resonance_frequency(inductance_h: f64, capacitance_f: f64) -> f64 {
    1.0 / (std::f64::consts::TAU * (inductance_h * capacitance_f).sqrt())
}

/// The ideal (unrounded) conversion result for a sensor frequency: `f * 2^28 / f_ref`.
pub fn frequency_to_code(f_sensor_hz: f64, f_ref_hz: f64) -> f64 {
    f_sensor_hz * CODE_SCALE / f_ref_hz
}

/// The sensor frequency a code stands for, Hz: `code * f_ref / 2^28`.
pub fn code_to_frequency(code: u32, f_ref_hz: f64) -> f64 {
    code as f64 * f_ref_hz / CODE_SCALE
}

/// Round an ideal code to the 28-bit result. Values past 2^28 - 1 saturate with
/// [`FLAG_OVER_RANGE`]; values below 0 (or not finite) give 0 with [`FLAG_UNDER_RANGE`].
pub fn quantize_code(ideal: f64) -> LdcReading {
    if !ideal.is_finite() || ideal < 0.0 {
        return LdcReading { code: 0, flags: FLAG_UNDER_RANGE };
    }
    let r = ideal.round();
    if r > CODE_MAX as f64 {
        LdcReading { code: CODE_MAX, flags: FLAG_OVER_RANGE }
    } else {
        LdcReading { code: r as u32, flags: 0 }
    }
}

/// Check a code read from elsewhere (a file): flags [`FLAG_OVER_RANGE`] when it does not fit
/// 28 bits (the code is then saturated).
pub fn check_code(code: u64) -> LdcReading {
    if code > CODE_MAX as u64 {
        LdcReading { code: CODE_MAX, flags: FLAG_OVER_RANGE }
    } else {
        LdcReading { code: code as u32, flags: 0 }
    }
}

/// The DATAx_MSB and DATAx_LSB register words of a reading (flags in MSB bits 15..12).
pub fn to_registers(r: LdcReading) -> (u16, u16) {
    let msb = ((r.flags as u16 & 0xF) << 12) | ((r.code >> 16) as u16 & 0x0FFF);
    (msb, r.code as u16)
}

/// A reading from the DATAx_MSB and DATAx_LSB register words.
pub fn from_registers(msb: u16, lsb: u16) -> LdcReading {
    LdcReading { code: (((msb & 0x0FFF) as u32) << 16) | lsb as u32, flags: (msb >> 12) as u8 }
}

/// Short names of the set flags, e.g. "UR|WD" ("" when clean).
pub fn flag_names(flags: u8) -> String {
    let names = [(FLAG_UNDER_RANGE, "UR"), (FLAG_OVER_RANGE, "OR"), (FLAG_WATCHDOG, "WD"), (FLAG_AMPLITUDE, "AE")];
    names.iter().filter(|(b, _)| flags & b != 0).map(|(_, n)| *n).collect::<Vec<_>>().join("|")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tank_and_code_by_hand() {
        // 18 µH, 100 pF: sqrt(1.8e-15) = 4.2426e-8 s, f = 1/(2 pi 4.2426e-8) = 3.7513 MHz.
        let f = resonance_frequency(18e-6, 100e-12);
        assert!((f - 3.751_318e6).abs() < 10.0, "{f}");
        // code = f / 40 MHz * 2^28 = 0.093783 * 268435456 = 25.174 million.
        let c = frequency_to_code(f, 40e6);
        assert!((c - 25_174_800.0).abs() < 1000.0, "{c}");
        let q = quantize_code(c);
        assert_eq!(q.flags, 0);
        assert!((code_to_frequency(q.code, 40e6) - f).abs() < 1.0);
    }

    #[test]
    fn range_flags() {
        assert_eq!(quantize_code(3e8), LdcReading { code: CODE_MAX, flags: FLAG_OVER_RANGE });
        assert_eq!(quantize_code(-1.0).flags, FLAG_UNDER_RANGE);
        assert_eq!(quantize_code(f64::NAN).flags, FLAG_UNDER_RANGE);
        assert_eq!(check_code(1 << 28).flags, FLAG_OVER_RANGE);
        assert_eq!(check_code(5).flags, 0);
    }

    #[test]
    fn registers_round_trip() {
        let r = LdcReading { code: 0x0ABC_DEF1 & CODE_MAX, flags: FLAG_WATCHDOG | FLAG_AMPLITUDE };
        let (m, l) = to_registers(r);
        assert_eq!(m >> 12, 0x3);
        assert_eq!(from_registers(m, l), r);
        assert_eq!(flag_names(FLAG_UNDER_RANGE | FLAG_WATCHDOG), "UR|WD");
    }
}
