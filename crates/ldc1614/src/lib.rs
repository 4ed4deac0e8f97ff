//! # ldc1614: a `no_std` embedded-hal 1.0 driver for the TI LDC1614
//!
//! The LDC1614 is a 4-channel, 28-bit inductance-to-digital converter: each channel drives an
//! LC tank and reports its resonance frequency as a code, `f_sensor = FIN_SEL x f_REF x code /
//! 2^28`. The ncasense sensor board reads its 16 coils through four of them (two per I2C bus),
//! so this driver is what the board's micro-controller runs; it needs neither `std` nor an
//! allocator, only an [`embedded_hal::i2c::I2c`] bus.
//!
//! - [`registers`]: the register map (addresses 0x00..=0x21, 0x7E, 0x7F, as in TI's datasheet)
//!   and typed register values;
//! - [`config`]: the start-up configuration ([`DeviceConfig::BOARD`] scans channels 0-3) and its
//!   range checks;
//! - [`Ldc1614`]: the driver: [`Ldc1614::init`] checks the manufacturer and device ids, writes
//!   the configuration while the chip sleeps and wakes it; [`Ldc1614::read_all`] returns the
//!   four 28-bit codes with their error flags.
//!
//! Registers are 16 bits, MSB first: a write is `[address, msb, lsb]`, a read is a write of
//! `[address]` followed by a repeated-start read of two bytes.
#![forbid(unsafe_code)]
#![no_std]
#![deny(missing_docs)]

pub mod config;
pub mod registers;

use embedded_hal::i2c::I2c;

pub use config::{ChannelConfig, ConfigError, DeviceConfig};
pub use registers::{
    code_for_frequency, sensor_frequency, Channel, ChannelReading, ClockDividers, ClockSource, Deglitch, ErrorFlags,
    Register, Sequence, Status, DEVICE_ID, MANUFACTURER_ID, MAX_CODE,
};

/// The 7-bit I2C address, set by the ADDR pin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Address {
    /// ADDR low: 0x2A.
    AddrLow = 0x2A,
    /// ADDR high: 0x2B.
    AddrHigh = 0x2B,
}

/// What can go wrong talking to the chip; `E` is the bus's own error type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Error<E> {
    /// The I2C transfer failed.
    Bus(E),
    /// MANUFACTURER_ID (0x7E) did not read 0x5449: no LDC at this address, or another vendor.
    WrongManufacturerId {
        /// The value read.
        found: u16,
    },
    /// DEVICE_ID (0x7F) did not read 0x3055: another part (the LDC131x read 0x3054).
    WrongDeviceId {
        /// The value read.
        found: u16,
    },
    /// The configuration has a reserved value; nothing was written.
    Config(ConfigError),
}

impl<E> From<ConfigError> for Error<E> {
    fn from(e: ConfigError) -> Self {
        Error::Config(e)
    }
}

impl<E: core::fmt::Debug> core::fmt::Display for Error<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Bus(e) => write!(f, "I2C bus error: {e:?}"),
            Error::WrongManufacturerId { found } => {
                write!(f, "MANUFACTURER_ID (0x7E) reads {found:#06x}; expected {MANUFACTURER_ID:#06x}")
            }
            Error::WrongDeviceId { found } => {
                write!(f, "DEVICE_ID (0x7F) reads {found:#06x}; expected {DEVICE_ID:#06x} (LDC1612/LDC1614)")
            }
            Error::Config(e) => write!(f, "invalid LDC1614 configuration: {e}"),
        }
    }
}

/// One LDC1614 on an I2C bus.
#[derive(Debug)]
pub struct Ldc1614<I2C> {
    i2c: I2C,
    address: u8,
}

impl<I2C: I2c> Ldc1614<I2C> {
    /// A driver for the chip at `address`; talks to nothing until called.
    pub fn new(i2c: I2C, address: Address) -> Self {
        Ldc1614 { i2c, address: address as u8 }
    }

    /// Give the bus back.
    pub fn release(self) -> I2C {
        self.i2c
    }

    /// The 7-bit address in use.
    pub fn address(&self) -> u8 {
        self.address
    }

    /// Read a 16-bit register (MSB first).
    pub fn read_register(&mut self, register: u8) -> Result<u16, Error<I2C::Error>> {
        let mut buf = [0u8; 2];
        self.i2c.write_read(self.address, &[register], &mut buf).map_err(Error::Bus)?;
        Ok(u16::from_be_bytes(buf))
    }

    /// Write a 16-bit register (MSB first).
    pub fn write_register(&mut self, register: u8, value: u16) -> Result<(), Error<I2C::Error>> {
        let [msb, lsb] = value.to_be_bytes();
        self.i2c.write(self.address, &[register, msb, lsb]).map_err(Error::Bus)
    }

    /// Read MANUFACTURER_ID (0x7E) and DEVICE_ID (0x7F).
    pub fn ids(&mut self) -> Result<(u16, u16), Error<I2C::Error>> {
        let manufacturer = self.read_register(Register::ManufacturerId.address())?;
        let device = self.read_register(Register::DeviceId.address())?;
        Ok((manufacturer, device))
    }

    /// Check that the chip is an LDC1612/LDC1614 from TI.
    pub fn verify_ids(&mut self) -> Result<(), Error<I2C::Error>> {
        let manufacturer = self.read_register(Register::ManufacturerId.address())?;
        if manufacturer != MANUFACTURER_ID {
            return Err(Error::WrongManufacturerId { found: manufacturer });
        }
        let device = self.read_register(Register::DeviceId.address())?;
        if device != DEVICE_ID {
            return Err(Error::WrongDeviceId { found: device });
        }
        Ok(())
    }

    /// Reset every register to its default (RESET_DEV, 0x1C, bit 15); the chip then sleeps.
    pub fn reset(&mut self) -> Result<(), Error<I2C::Error>> {
        self.write_register(Register::ResetDev.address(), registers::RESET_DEV_BIT)
    }

    /// Start the chip: check the configuration (nothing is written if it is invalid), verify
    /// the ids, put the chip to sleep, write each channel's RCOUNT, SETTLECOUNT, OFFSET,
    /// CLOCK_DIVIDERS and DRIVE_CURRENT, then ERROR_CONFIG and MUX_CONFIG, and finally CONFIG
    /// with sleep off, which starts the conversions.
    pub fn init(&mut self, config: &DeviceConfig) -> Result<(), Error<I2C::Error>> {
        config.validate()?;
        self.verify_ids()?;
        self.write_register(Register::Config.address(), config.config_register(true).bits())?;
        for ch in Channel::ALL {
            let c = &config.channels[ch.index()];
            self.write_register(ch.rcount(), c.rcount)?;
            self.write_register(ch.settlecount(), c.settlecount)?;
            self.write_register(ch.offset(), c.offset)?;
            self.write_register(ch.clock_dividers(), c.dividers.bits())?;
            self.write_register(ch.drive_current(), c.drive.bits())?;
        }
        self.write_register(Register::ErrorConfig.address(), config.error_config.0)?;
        self.write_register(Register::MuxConfig.address(), config.mux_register().bits())?;
        self.write_register(Register::Config.address(), config.config_register(false).bits())
    }

    /// Put the chip to sleep (conversions stop) or wake it, keeping the rest of `config`.
    pub fn set_sleep(&mut self, config: &DeviceConfig, sleep: bool) -> Result<(), Error<I2C::Error>> {
        self.write_register(Register::Config.address(), config.config_register(sleep).bits())
    }

    /// Read STATUS (0x18). Reading it clears the latched error bits.
    pub fn status(&mut self) -> Result<Status, Error<I2C::Error>> {
        self.read_register(Register::Status.address()).map(Status)
    }

    /// Read one channel's latest result: DATAx_MSB first (which carries the flags and latches
    /// the result), then DATAx_LSB.
    pub fn read_channel(&mut self, channel: Channel) -> Result<ChannelReading, Error<I2C::Error>> {
        let msb = self.read_register(channel.data_msb())?;
        let lsb = self.read_register(channel.data_lsb())?;
        Ok(ChannelReading::from_registers(msb, lsb))
    }

    /// Read all four channels, channel 0 first.
    pub fn read_all(&mut self) -> Result<[ChannelReading; 4], Error<I2C::Error>> {
        let mut out = [ChannelReading::default(); 4];
        for ch in Channel::ALL {
            out[ch.index()] = self.read_channel(ch)?;
        }
        Ok(out)
    }
}
