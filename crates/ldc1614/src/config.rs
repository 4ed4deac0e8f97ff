//! The device configuration the driver writes at start-up, with its checks.
//!
//! A [`DeviceConfig`] holds one [`ChannelConfig`] per channel plus the chip-wide settings
//! (autoscan sequence, deglitch filter, clock source, error reporting). [`DeviceConfig::validate`]
//! rejects values the datasheet marks as reserved before anything is written to the bus.

use crate::registers::{
    Channel, ClockDividers, ClockSource, ConfigRegister, Deglitch, DriveCurrent, ErrorConfig, MuxConfig, Sequence,
};

/// The smallest RCOUNT the LDC161x accepts (values 0x0000..=0x00FF are reserved).
pub const MIN_RCOUNT: u16 = 0x0100;
/// The largest IDRIVE setting (5 bits).
pub const MAX_IDRIVE: u8 = 31;
/// The largest FREF_DIVIDER (10 bits).
pub const MAX_FREF_DIVIDER: u16 = 0x3FF;

/// Settings of one conversion channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ChannelConfig {
    /// RCOUNTx: conversion time = RCOUNT x 16 / f_REF; at least [`MIN_RCOUNT`].
    pub rcount: u16,
    /// SETTLECOUNTx: settle time = SETTLECOUNT x 16 / f_REF (0 and 1 both mean 32 / f_REF).
    pub settlecount: u16,
    /// OFFSETx: subtracted from the conversion result (scaled by 2^12 / 2^16 on the 28-bit code).
    pub offset: u16,
    /// FIN_SEL and FREF_DIVIDER.
    pub dividers: ClockDividers,
    /// IDRIVE (used when RP_OVERRIDE_EN is set).
    pub drive: DriveCurrent,
}

impl ChannelConfig {
    /// A starting point for the ncasense board's 30 mm planar coils with a 40 MHz external
    /// clock: f_REF = 40 MHz (divider 1), differential sensor (FIN_SEL 1), RCOUNT 0x2000
    /// (3.28 ms conversion), SETTLECOUNT 0x000A (4 us), no offset, IDRIVE 15. Four channels
    /// then convert in about 13 ms, well inside the 50 ms of a 20 Hz frame. Tune IDRIVE so the
    /// sensor amplitude sits between 1.2 V and 1.8 V on your coils.
    pub const BOARD: ChannelConfig = ChannelConfig {
        rcount: 0x2000,
        settlecount: 0x000A,
        offset: 0,
        dividers: ClockDividers { fin_divider: 1, fref_divider: 1 },
        drive: DriveCurrent { idrive: 15 },
    };

    /// Conversion time in seconds for a reference clock of `clock_hz`.
    pub fn conversion_time_s(&self, clock_hz: f64) -> f64 {
        let fref = clock_hz / self.dividers.fref_divider.max(1) as f64;
        self.rcount as f64 * 16.0 / fref
    }
}

/// Everything the driver writes at initialisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DeviceConfig {
    /// Per-channel settings, indexed by [`Channel::index`]. Channels outside the autoscan
    /// sequence are written too (harmless) so the chip is in a known state.
    pub channels: [ChannelConfig; 4],
    /// Convert several channels in turn (`Some`) or only one (`None`: the given channel).
    pub autoscan: Option<Sequence>,
    /// The single channel converted when `autoscan` is `None`.
    pub single_channel: Channel,
    /// Input deglitch filter: the lowest setting above the sensor frequency.
    pub deglitch: Deglitch,
    /// Reference clock source.
    pub clock_source: ClockSource,
    /// Use the DRIVE_CURRENT registers (recommended) instead of the automatic Rp measurement.
    pub rp_override: bool,
    /// Disable the automatic amplitude correction (recommended for best accuracy).
    pub auto_amplitude_disable: bool,
    /// Low-power sensor activation instead of full current.
    pub low_power_activation: bool,
    /// Drive channel 0 with more than 1.5 mA (single-channel mode only).
    pub high_current_drive: bool,
    /// Which error conditions are reported in the DATA registers and on INTB.
    pub error_config: ErrorConfig,
}

impl DeviceConfig {
    /// The ncasense board: every chip scans channels 0-3 with [`ChannelConfig::BOARD`], a
    /// 3.3 MHz deglitch filter (the coils resonate at 1..3 MHz), an external clock, Rp override,
    /// auto-amplitude off, and every error flag reported in the data words.
    pub const BOARD: DeviceConfig = DeviceConfig {
        channels: [ChannelConfig::BOARD; 4],
        autoscan: Some(Sequence::Ch0To3),
        single_channel: Channel::Ch0,
        deglitch: Deglitch::Mhz3_3,
        clock_source: ClockSource::External,
        rp_override: true,
        auto_amplitude_disable: true,
        low_power_activation: false,
        high_current_drive: false,
        error_config: ErrorConfig::REPORT_ALL_IN_DATA,
    };

    /// The channels converted, in order.
    pub fn active_channels(&self) -> &'static [Channel] {
        match self.autoscan {
            None => match self.single_channel {
                Channel::Ch0 => &Channel::ALL[0..1],
                Channel::Ch1 => &Channel::ALL[1..2],
                Channel::Ch2 => &Channel::ALL[2..3],
                Channel::Ch3 => &Channel::ALL[3..4],
            },
            Some(seq) => &Channel::ALL[..seq.channel_count()],
        }
    }

    /// MUX_CONFIG for this configuration.
    pub fn mux_register(&self) -> MuxConfig {
        MuxConfig {
            autoscan: self.autoscan.is_some(),
            sequence: self.autoscan.unwrap_or(Sequence::Ch0To1),
            deglitch: self.deglitch,
        }
    }

    /// CONFIG for this configuration, asleep or converting.
    pub fn config_register(&self, sleep: bool) -> ConfigRegister {
        ConfigRegister {
            active_channel: self.single_channel,
            sleep,
            rp_override: self.rp_override,
            low_power_activation: self.low_power_activation,
            auto_amplitude_disable: self.auto_amplitude_disable,
            clock_source: self.clock_source,
            intb_disable: false,
            high_current_drive: self.high_current_drive,
        }
    }

    /// Check every value against the ranges of the datasheet.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for ch in Channel::ALL {
            let c = &self.channels[ch.index()];
            if c.rcount < MIN_RCOUNT {
                return Err(ConfigError::RcountTooSmall { channel: ch, value: c.rcount });
            }
            if !(1..=2).contains(&c.dividers.fin_divider) {
                return Err(ConfigError::FinDivider { channel: ch, value: c.dividers.fin_divider });
            }
            if c.dividers.fref_divider == 0 || c.dividers.fref_divider > MAX_FREF_DIVIDER {
                return Err(ConfigError::FrefDivider { channel: ch, value: c.dividers.fref_divider });
            }
            if c.drive.idrive > MAX_IDRIVE {
                return Err(ConfigError::DriveCurrent { channel: ch, value: c.drive.idrive });
            }
        }
        if self.high_current_drive && (self.autoscan.is_some() || self.single_channel != Channel::Ch0) {
            return Err(ConfigError::HighCurrentNeedsChannel0);
        }
        Ok(())
    }
}

/// A configuration value outside the datasheet's accepted range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// RCOUNT below [`MIN_RCOUNT`].
    RcountTooSmall {
        /// The channel.
        channel: Channel,
        /// The rejected value.
        value: u16,
    },
    /// FIN_SEL not 1 or 2.
    FinDivider {
        /// The channel.
        channel: Channel,
        /// The rejected value.
        value: u8,
    },
    /// FREF_DIVIDER not in 1..=1023.
    FrefDivider {
        /// The channel.
        channel: Channel,
        /// The rejected value.
        value: u16,
    },
    /// IDRIVE above [`MAX_IDRIVE`].
    DriveCurrent {
        /// The channel.
        channel: Channel,
        /// The rejected value.
        value: u8,
    },
    /// HIGH_CURRENT_DRV is only allowed for channel 0 without autoscan.
    HighCurrentNeedsChannel0,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::RcountTooSmall { channel, value } => {
                write!(f, "RCOUNT{} = {value:#06x}; accepted range is 0x0100..=0xFFFF", channel.index())
            }
            ConfigError::FinDivider { channel, value } => {
                write!(f, "FIN_SEL of channel {} = {value}; accepted values are 1 and 2", channel.index())
            }
            ConfigError::FrefDivider { channel, value } => {
                write!(f, "FREF_DIVIDER of channel {} = {value}; accepted range is 1..=1023", channel.index())
            }
            ConfigError::DriveCurrent { channel, value } => {
                write!(f, "IDRIVE of channel {} = {value}; accepted range is 0..=31", channel.index())
            }
            ConfigError::HighCurrentNeedsChannel0 => {
                write!(f, "HIGH_CURRENT_DRV needs single-channel mode on channel 0 (autoscan off)")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_config_is_valid_and_fits_a_20hz_frame() {
        let c = DeviceConfig::BOARD;
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.active_channels(), &Channel::ALL);
        let t: f64 = c.active_channels().iter().map(|ch| c.channels[ch.index()].conversion_time_s(40.0e6)).sum();
        assert!(t < 0.05, "{t}");
        assert_eq!(c.mux_register().bits(), 0xC20C);
        assert_eq!(c.config_register(false).bits(), 0x1601);
        assert_eq!(c.config_register(true).bits(), 0x3601);
    }

    #[test]
    fn reserved_values_are_rejected() {
        let mut c = DeviceConfig::BOARD;
        c.channels[2].rcount = 0x00FF;
        assert_eq!(c.validate(), Err(ConfigError::RcountTooSmall { channel: Channel::Ch2, value: 0xFF }));
        let mut c = DeviceConfig::BOARD;
        c.channels[1].dividers.fin_divider = 3;
        assert!(matches!(c.validate(), Err(ConfigError::FinDivider { .. })));
        let mut c = DeviceConfig::BOARD;
        c.channels[0].dividers.fref_divider = 0;
        assert!(matches!(c.validate(), Err(ConfigError::FrefDivider { .. })));
        let mut c = DeviceConfig::BOARD;
        c.channels[3].drive.idrive = 32;
        assert!(matches!(c.validate(), Err(ConfigError::DriveCurrent { .. })));
        let mut c = DeviceConfig::BOARD;
        c.high_current_drive = true;
        assert_eq!(c.validate(), Err(ConfigError::HighCurrentNeedsChannel0));
        c.autoscan = None;
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.active_channels(), &[Channel::Ch0]);
    }
}
