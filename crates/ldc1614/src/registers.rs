//! The LDC1614 register map and typed register values.
//!
//! Every register is 16 bits wide and travels MSB first. Addresses and bit fields are those of
//! TI's public datasheet (LDC1612/LDC1614, SNOSCY9, section "Register Maps"); each item below
//! names its address. Typed values convert to and from the raw 16-bit word with `bits()` /
//! `from_bits()`, so the driver never shifts bits by hand.

/// Register addresses (datasheet "Register Maps", Table 8).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Register {
    /// 0x00: channel 0 conversion result, error flags and DATA[27:16].
    DataMsb0 = 0x00,
    /// 0x01: channel 0 conversion result DATA[15:0].
    DataLsb0 = 0x01,
    /// 0x02: channel 1 error flags and DATA[27:16].
    DataMsb1 = 0x02,
    /// 0x03: channel 1 DATA[15:0].
    DataLsb1 = 0x03,
    /// 0x04: channel 2 error flags and DATA[27:16].
    DataMsb2 = 0x04,
    /// 0x05: channel 2 DATA[15:0].
    DataLsb2 = 0x05,
    /// 0x06: channel 3 error flags and DATA[27:16].
    DataMsb3 = 0x06,
    /// 0x07: channel 3 DATA[15:0].
    DataLsb3 = 0x07,
    /// 0x08: channel 0 reference count (conversion time = RCOUNT x 16 / f_REF).
    Rcount0 = 0x08,
    /// 0x09: channel 1 reference count.
    Rcount1 = 0x09,
    /// 0x0A: channel 2 reference count.
    Rcount2 = 0x0A,
    /// 0x0B: channel 3 reference count.
    Rcount3 = 0x0B,
    /// 0x0C: channel 0 conversion offset (subtracted from DATA).
    Offset0 = 0x0C,
    /// 0x0D: channel 1 conversion offset.
    Offset1 = 0x0D,
    /// 0x0E: channel 2 conversion offset.
    Offset2 = 0x0E,
    /// 0x0F: channel 3 conversion offset.
    Offset3 = 0x0F,
    /// 0x10: channel 0 settling count (settle time = SETTLECOUNT x 16 / f_REF).
    Settlecount0 = 0x10,
    /// 0x11: channel 1 settling count.
    Settlecount1 = 0x11,
    /// 0x12: channel 2 settling count.
    Settlecount2 = 0x12,
    /// 0x13: channel 3 settling count.
    Settlecount3 = 0x13,
    /// 0x14: channel 0 clock dividers (FIN_SEL, FREF_DIVIDER).
    ClockDividers0 = 0x14,
    /// 0x15: channel 1 clock dividers.
    ClockDividers1 = 0x15,
    /// 0x16: channel 2 clock dividers.
    ClockDividers2 = 0x16,
    /// 0x17: channel 3 clock dividers.
    ClockDividers3 = 0x17,
    /// 0x18: device status (read only).
    Status = 0x18,
    /// 0x19: error reporting configuration.
    ErrorConfig = 0x19,
    /// 0x1A: conversion configuration (active channel, sleep, clock source, drive options).
    Config = 0x1A,
    /// 0x1B: channel multiplexing (autoscan, sequence, input deglitch filter).
    MuxConfig = 0x1B,
    /// 0x1C: reset device (write bit 15).
    ResetDev = 0x1C,
    /// 0x1E: channel 0 sensor drive current.
    DriveCurrent0 = 0x1E,
    /// 0x1F: channel 1 sensor drive current.
    DriveCurrent1 = 0x1F,
    /// 0x20: channel 2 sensor drive current.
    DriveCurrent2 = 0x20,
    /// 0x21: channel 3 sensor drive current.
    DriveCurrent3 = 0x21,
    /// 0x7E: manufacturer id, reads [`MANUFACTURER_ID`].
    ManufacturerId = 0x7E,
    /// 0x7F: device id, reads [`DEVICE_ID`].
    DeviceId = 0x7F,
}

/// The value of MANUFACTURER_ID (0x7E): "TI" in ASCII.
pub const MANUFACTURER_ID: u16 = 0x5449;
/// The value of DEVICE_ID (0x7F) for the LDC1612/LDC1614 (the 12-bit LDC131x read 0x3054).
pub const DEVICE_ID: u16 = 0x3055;
/// The value written to RESET_DEV (0x1C) to reset the device: bit 15.
pub const RESET_DEV_BIT: u16 = 1 << 15;

impl Register {
    /// The register's 8-bit address.
    pub const fn address(self) -> u8 {
        self as u8
    }
}

/// One of the four conversion channels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// Channel 0 (IN0A/IN0B).
    Ch0 = 0,
    /// Channel 1 (IN1A/IN1B).
    Ch1 = 1,
    /// Channel 2 (IN2A/IN2B).
    Ch2 = 2,
    /// Channel 3 (IN3A/IN3B).
    Ch3 = 3,
}

impl Channel {
    /// All four channels in order.
    pub const ALL: [Channel; 4] = [Channel::Ch0, Channel::Ch1, Channel::Ch2, Channel::Ch3];

    /// The channel's index, 0..=3.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The channel with index `i`, if `i <= 3`.
    pub const fn from_index(i: usize) -> Option<Channel> {
        match i {
            0 => Some(Channel::Ch0),
            1 => Some(Channel::Ch1),
            2 => Some(Channel::Ch2),
            3 => Some(Channel::Ch3),
            _ => None,
        }
    }

    /// DATAx_MSB: 0x00, 0x02, 0x04, 0x06.
    pub const fn data_msb(self) -> u8 {
        2 * self as u8
    }
    /// DATAx_LSB: 0x01, 0x03, 0x05, 0x07.
    pub const fn data_lsb(self) -> u8 {
        2 * self as u8 + 1
    }
    /// RCOUNTx: 0x08..=0x0B.
    pub const fn rcount(self) -> u8 {
        0x08 + self as u8
    }
    /// OFFSETx: 0x0C..=0x0F.
    pub const fn offset(self) -> u8 {
        0x0C + self as u8
    }
    /// SETTLECOUNTx: 0x10..=0x13.
    pub const fn settlecount(self) -> u8 {
        0x10 + self as u8
    }
    /// CLOCK_DIVIDERSx: 0x14..=0x17.
    pub const fn clock_dividers(self) -> u8 {
        0x14 + self as u8
    }
    /// DRIVE_CURRENTx: 0x1E..=0x21.
    pub const fn drive_current(self) -> u8 {
        0x1E + self as u8
    }
}

/// The four error flags carried in bits 15..12 of DATAx_MSB, kept in that order in the low
/// nibble: bit 3 = ERR_UR (under-range), bit 2 = ERR_OR (over-range), bit 1 = ERR_WD
/// (watchdog timeout: the sensor did not oscillate), bit 0 = ERR_AE (amplitude error).
///
/// The flags are reported only when the matching `*_ERR2OUT` bits of ERROR_CONFIG are set, and
/// reading the MSB register clears them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ErrorFlags(u8);

impl ErrorFlags {
    /// Under-range (ERR_UR, DATAx_MSB bit 15).
    pub const UNDER_RANGE: ErrorFlags = ErrorFlags(0b1000);
    /// Over-range (ERR_OR, DATAx_MSB bit 14).
    pub const OVER_RANGE: ErrorFlags = ErrorFlags(0b0100);
    /// Watchdog timeout (ERR_WD, DATAx_MSB bit 13).
    pub const WATCHDOG: ErrorFlags = ErrorFlags(0b0010);
    /// Amplitude high or low (ERR_AE, DATAx_MSB bit 12).
    pub const AMPLITUDE: ErrorFlags = ErrorFlags(0b0001);
    /// No flag set.
    pub const NONE: ErrorFlags = ErrorFlags(0);

    /// The flags from a nibble (bits above 3 are ignored).
    pub const fn from_bits(bits: u8) -> ErrorFlags {
        ErrorFlags(bits & 0x0F)
    }
    /// The flags as a nibble (UR, OR, WD, AE from bit 3 to bit 0).
    pub const fn bits(self) -> u8 {
        self.0
    }
    /// Whether every flag of `other` is set in `self`.
    pub const fn contains(self, other: ErrorFlags) -> bool {
        self.0 & other.0 == other.0
    }
    /// Whether no flag is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// The union of two flag sets.
    pub const fn union(self, other: ErrorFlags) -> ErrorFlags {
        ErrorFlags(self.0 | other.0)
    }
}

/// The largest 28-bit conversion code.
pub const MAX_CODE: u32 = (1 << 28) - 1;

/// One channel's conversion result: the 28-bit code and its error flags.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ChannelReading {
    /// DATA[27:0]: `f_sensor = FIN_SEL x f_REF x code / 2^28`.
    pub code: u32,
    /// The error flags reported with the result.
    pub flags: ErrorFlags,
}

impl ChannelReading {
    /// Combine the DATAx_MSB and DATAx_LSB words.
    pub const fn from_registers(msb: u16, lsb: u16) -> ChannelReading {
        ChannelReading {
            code: ((msb as u32 & 0x0FFF) << 16) | lsb as u32,
            flags: ErrorFlags::from_bits((msb >> 12) as u8),
        }
    }

    /// The reading as one 32-bit word, exactly as the two registers hold it: flags in bits
    /// 31..28 (UR, OR, WD, AE), the code in bits 27..0.
    pub const fn to_word(self) -> u32 {
        ((self.flags.bits() as u32) << 28) | (self.code & MAX_CODE)
    }

    /// The inverse of [`ChannelReading::to_word`].
    pub const fn from_word(word: u32) -> ChannelReading {
        ChannelReading { code: word & MAX_CODE, flags: ErrorFlags::from_bits((word >> 28) as u8) }
    }

    /// The sensor frequency in hertz for this code; see [`sensor_frequency`].
    pub fn frequency_hz(self, dividers: ClockDividers, clock_hz: f64) -> f64 {
        sensor_frequency(self.code, dividers, clock_hz)
    }
}

/// Sensor frequency from a code: `f_sensor = FIN_SEL x f_REF x code / 2^28`, where
/// `f_REF = clock_hz / FREF_DIVIDER` (datasheet "Sensor Frequency" equation). `clock_hz` is the
/// reference clock at the CLKIN pin (external) or the internal oscillator (about 43.4 MHz).
/// A divider of zero (reserved) is taken as one.
pub fn sensor_frequency(code: u32, dividers: ClockDividers, clock_hz: f64) -> f64 {
    let fref = clock_hz / dividers.fref_divider.max(1) as f64;
    dividers.fin_divider.max(1) as f64 * fref * (code & MAX_CODE) as f64 / (1u64 << 28) as f64
}

/// The inverse of [`sensor_frequency`]: the code a sensor at `frequency_hz` produces, clamped
/// to 0..=[`MAX_CODE`].
pub fn code_for_frequency(frequency_hz: f64, dividers: ClockDividers, clock_hz: f64) -> u32 {
    let fref = clock_hz / dividers.fref_divider.max(1) as f64;
    let code = frequency_hz * (1u64 << 28) as f64 / (dividers.fin_divider.max(1) as f64 * fref);
    if code.is_nan() || code <= 0.0 {
        0
    } else if code >= MAX_CODE as f64 {
        MAX_CODE
    } else {
        (code + 0.5) as u32
    }
}

/// CLOCK_DIVIDERSx (0x14..=0x17): bits 15..12 CHx_FIN_SEL (1: divide by 1 for differential
/// sensors at 0.01..8.75 MHz; 2: divide by 2 for single-ended sensors or 5..10 MHz), bits 9..0
/// CHx_FREF_DIVIDER (f_REF = f_CLK / divider, 1..=1023).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ClockDividers {
    /// FIN_SEL, the sensor input divider (1 or 2).
    pub fin_divider: u8,
    /// FREF_DIVIDER, 1..=1023.
    pub fref_divider: u16,
}

impl ClockDividers {
    /// The register word.
    pub const fn bits(self) -> u16 {
        ((self.fin_divider as u16 & 0xF) << 12) | (self.fref_divider & 0x3FF)
    }
    /// Decode the register word.
    pub const fn from_bits(bits: u16) -> ClockDividers {
        ClockDividers { fin_divider: (bits >> 12) as u8, fref_divider: bits & 0x3FF }
    }
}

/// STATUS (0x18, read only): the channel of the last error, the latched error conditions, data
/// ready and the unread-conversion flag of each channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Status(pub u16);

impl Status {
    /// ERR_CHAN (bits 15..14): the channel the error flags refer to.
    pub const fn error_channel(self) -> Channel {
        match (self.0 >> 14) & 0b11 {
            0 => Channel::Ch0,
            1 => Channel::Ch1,
            2 => Channel::Ch2,
            _ => Channel::Ch3,
        }
    }
    /// ERR_UR (bit 13): conversion under-range.
    pub const fn under_range(self) -> bool {
        self.0 & (1 << 13) != 0
    }
    /// ERR_OR (bit 12): conversion over-range.
    pub const fn over_range(self) -> bool {
        self.0 & (1 << 12) != 0
    }
    /// ERR_WD (bit 11): watchdog timeout.
    pub const fn watchdog(self) -> bool {
        self.0 & (1 << 11) != 0
    }
    /// ERR_AHE (bit 10): sensor amplitude too high.
    pub const fn amplitude_high(self) -> bool {
        self.0 & (1 << 10) != 0
    }
    /// ERR_ALE (bit 9): sensor amplitude too low.
    pub const fn amplitude_low(self) -> bool {
        self.0 & (1 << 9) != 0
    }
    /// ERR_ZC (bit 8): zero-count error.
    pub const fn zero_count(self) -> bool {
        self.0 & (1 << 8) != 0
    }
    /// DRDY (bit 6): a new conversion result is ready.
    pub const fn data_ready(self) -> bool {
        self.0 & (1 << 6) != 0
    }
    /// UNREADCONVx (bits 3..0, channel 0 in bit 3): channel `ch` holds an unread result.
    pub const fn unread_conversion(self, ch: Channel) -> bool {
        self.0 & (1 << (3 - ch as u16)) != 0
    }
}

/// ERROR_CONFIG (0x19): which conditions are reported in the DATA registers (`*_ERR2OUT`,
/// bits 15..11) and which assert the INTB pin (`*_ERR2INT`, bits 7..2, and DRDY_2INT, bit 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ErrorConfig(pub u16);

impl ErrorConfig {
    /// UR/OR/WD/AH/AL reported in DATAx_MSB (bits 15..11) and data-ready on INTB (bit 0):
    /// 0xF801. This is what the board uses, so every reading carries its flags.
    pub const REPORT_ALL_IN_DATA: ErrorConfig = ErrorConfig(0xF801);
    /// UR_ERR2OUT (bit 15).
    pub const UR_TO_DATA: u16 = 1 << 15;
    /// OR_ERR2OUT (bit 14).
    pub const OR_TO_DATA: u16 = 1 << 14;
    /// WD_ERR2OUT (bit 13).
    pub const WD_TO_DATA: u16 = 1 << 13;
    /// AH_ERR2OUT (bit 12).
    pub const AH_TO_DATA: u16 = 1 << 12;
    /// AL_ERR2OUT (bit 11).
    pub const AL_TO_DATA: u16 = 1 << 11;
    /// DRDY_2INT (bit 0).
    pub const DRDY_TO_INTB: u16 = 1;
}

/// The input deglitch filter of MUX_CONFIG bits 2..0; pick the lowest setting above the
/// sensor frequency.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Deglitch {
    /// 1.0 MHz (b001).
    Mhz1 = 0b001,
    /// 3.3 MHz (b100).
    Mhz3_3 = 0b100,
    /// 10 MHz (b101).
    Mhz10 = 0b101,
    /// 33 MHz (b111).
    Mhz33 = 0b111,
}

impl Deglitch {
    /// The filter for a register value, if the value is one the datasheet defines.
    pub const fn from_bits(bits: u16) -> Option<Deglitch> {
        match bits & 0b111 {
            0b001 => Some(Deglitch::Mhz1),
            0b100 => Some(Deglitch::Mhz3_3),
            0b101 => Some(Deglitch::Mhz10),
            0b111 => Some(Deglitch::Mhz33),
            _ => None,
        }
    }
}

/// RR_SEQUENCE of MUX_CONFIG bits 14..13: the channels converted in turn when autoscan is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Sequence {
    /// Channels 0 and 1 (b00).
    Ch0To1 = 0b00,
    /// Channels 0, 1 and 2 (b01).
    Ch0To2 = 0b01,
    /// Channels 0, 1, 2 and 3 (b10).
    Ch0To3 = 0b10,
}

impl Sequence {
    /// How many channels the sequence converts.
    pub const fn channel_count(self) -> usize {
        self as usize + 2
    }
}

/// MUX_CONFIG (0x1B): bit 15 AUTOSCAN_EN, bits 14..13 RR_SEQUENCE, bits 12..3 reserved (must be
/// written as 00 0100 0001), bits 2..0 DEGLITCH.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MuxConfig {
    /// Convert the channels of `sequence` in turn (otherwise only CONFIG's ACTIVE_CHAN).
    pub autoscan: bool,
    /// The autoscan sequence.
    pub sequence: Sequence,
    /// The input deglitch filter.
    pub deglitch: Deglitch,
}

impl MuxConfig {
    /// The reserved bits 12..3 as the datasheet requires them written.
    pub const RESERVED: u16 = 0b00_0100_0001 << 3;

    /// The register word.
    pub const fn bits(self) -> u16 {
        ((self.autoscan as u16) << 15) | ((self.sequence as u16) << 13) | Self::RESERVED | self.deglitch as u16
    }
}

/// The reference clock source of CONFIG bit 9.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ClockSource {
    /// The internal oscillator (about 43.4 MHz, less stable).
    Internal,
    /// The CLKIN pin (an external oscillator; the datasheet recommends it for best accuracy).
    External,
}

/// CONFIG (0x1A): bits 15..14 ACTIVE_CHAN, 13 SLEEP_MODE_EN, 12 RP_OVERRIDE_EN,
/// 11 SENSOR_ACTIVATE_SEL (1 = low-power activation), 10 AUTO_AMP_DIS, 9 REF_CLK_SRC,
/// 7 INTB_DIS, 6 HIGH_CURRENT_DRV, bits 5..0 reserved (must be written as 000001).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ConfigRegister {
    /// The channel converted when autoscan is off.
    pub active_channel: Channel,
    /// Sleep mode (configuration registers may be changed safely only while asleep).
    pub sleep: bool,
    /// Use the DRIVE_CURRENT registers instead of the automatic Rp measurement.
    pub rp_override: bool,
    /// Low-power sensor activation instead of full current.
    pub low_power_activation: bool,
    /// Disable the automatic amplitude correction (recommended for best accuracy).
    pub auto_amplitude_disable: bool,
    /// Reference clock source.
    pub clock_source: ClockSource,
    /// Keep the INTB pin quiet.
    pub intb_disable: bool,
    /// Drive channel 0 with more than 1.5 mA (single-channel mode only).
    pub high_current_drive: bool,
}

impl ConfigRegister {
    /// The reserved bits 5..0 as the datasheet requires them written.
    pub const RESERVED: u16 = 0b00_0001;

    /// The register word.
    pub const fn bits(self) -> u16 {
        ((self.active_channel as u16) << 14)
            | ((self.sleep as u16) << 13)
            | ((self.rp_override as u16) << 12)
            | ((self.low_power_activation as u16) << 11)
            | ((self.auto_amplitude_disable as u16) << 10)
            | ((matches!(self.clock_source, ClockSource::External) as u16) << 9)
            | ((self.intb_disable as u16) << 7)
            | ((self.high_current_drive as u16) << 6)
            | Self::RESERVED
    }
}

/// DRIVE_CURRENTx (0x1E..=0x21): bits 15..11 IDRIVE (the sensor drive current setting, 0..=31,
/// used when RP_OVERRIDE_EN is set), bits 10..6 INIT_IDRIVE (read only: the current the
/// device chose at start-up), bits 5..0 reserved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DriveCurrent {
    /// IDRIVE, 0..=31 (16 uA at 0 up to 1.563 mA at 31, non-linear steps).
    pub idrive: u8,
}

impl DriveCurrent {
    /// The register word (INIT_IDRIVE and reserved bits written as 0).
    pub const fn bits(self) -> u16 {
        (self.idrive as u16 & 0x1F) << 11
    }
    /// IDRIVE from a register word.
    pub const fn from_bits(bits: u16) -> DriveCurrent {
        DriveCurrent { idrive: (bits >> 11) as u8 }
    }
    /// INIT_IDRIVE from a register word.
    pub const fn initial_idrive(bits: u16) -> u8 {
        ((bits >> 6) & 0x1F) as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_match_the_datasheet() {
        assert_eq!(Channel::Ch3.data_msb(), Register::DataMsb3.address());
        assert_eq!(Channel::Ch2.data_lsb(), Register::DataLsb2.address());
        assert_eq!(Channel::Ch1.rcount(), Register::Rcount1.address());
        assert_eq!(Channel::Ch3.offset(), Register::Offset3.address());
        assert_eq!(Channel::Ch0.settlecount(), Register::Settlecount0.address());
        assert_eq!(Channel::Ch2.clock_dividers(), Register::ClockDividers2.address());
        assert_eq!(Channel::Ch3.drive_current(), Register::DriveCurrent3.address());
        assert_eq!(Register::MuxConfig.address(), 0x1B);
        assert_eq!(Register::DeviceId.address(), 0x7F);
    }

    #[test]
    fn data_words_split_flags_and_code() {
        let r = ChannelReading::from_registers(0xA123, 0x4567);
        assert_eq!(r.code, 0x0123_4567);
        assert!(r.flags.contains(ErrorFlags::UNDER_RANGE) && r.flags.contains(ErrorFlags::WATCHDOG));
        assert!(!r.flags.contains(ErrorFlags::OVER_RANGE) && !r.flags.contains(ErrorFlags::AMPLITUDE));
        assert_eq!(r.to_word(), 0xA123_4567);
        assert_eq!(ChannelReading::from_word(0xA123_4567), r);
    }

    #[test]
    fn register_words_of_the_datasheet_examples() {
        // Autoscan of channels 0-3 with the 10 MHz filter; and the reset default 0x020F.
        let mux = MuxConfig { autoscan: true, sequence: Sequence::Ch0To3, deglitch: Deglitch::Mhz10 };
        assert_eq!(mux.bits(), 0xC20D);
        assert_eq!(MuxConfig { autoscan: false, sequence: Sequence::Ch0To1, deglitch: Deglitch::Mhz33 }.bits(), 0x020F);
        // CONFIG = 0x1601: channel 0, awake, Rp override, full-current activation, auto
        // amplitude off, external clock.
        let cfg = ConfigRegister {
            active_channel: Channel::Ch0,
            sleep: false,
            rp_override: true,
            low_power_activation: false,
            auto_amplitude_disable: true,
            clock_source: ClockSource::External,
            intb_disable: false,
            high_current_drive: false,
        };
        assert_eq!(cfg.bits(), 0x1601);
        assert_eq!(ClockDividers { fin_divider: 1, fref_divider: 2 }.bits(), 0x1002);
        assert_eq!(ClockDividers::from_bits(0x2001), ClockDividers { fin_divider: 2, fref_divider: 1 });
        assert_eq!(DriveCurrent { idrive: 0b11110 }.bits(), 0xF000);
    }

    #[test]
    fn status_bits() {
        let s = Status(0xA049); // ERR_CHAN 2, ERR_UR, DRDY, UNREADCONV0 and 3
        assert_eq!(s.error_channel(), Channel::Ch2);
        assert!(s.under_range() && !s.over_range() && s.data_ready());
        assert!(s.unread_conversion(Channel::Ch0) && s.unread_conversion(Channel::Ch3));
        assert!(!s.unread_conversion(Channel::Ch1));
    }

    #[test]
    fn frequency_round_trip() {
        let d = ClockDividers { fin_divider: 1, fref_divider: 1 };
        let code = code_for_frequency(3.0e6, d, 40.0e6);
        let f = sensor_frequency(code, d, 40.0e6);
        assert!((f - 3.0e6).abs() < 1.0, "{f}");
        assert_eq!(code_for_frequency(1.0e9, d, 40.0e6), MAX_CODE);
        assert_eq!(code_for_frequency(-1.0, d, 40.0e6), 0);
    }
}
