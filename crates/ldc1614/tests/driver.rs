//! The driver against scripted I2C transactions (embedded-hal-mock): every byte on the bus is
//! checked, in order.

use embedded_hal::i2c::ErrorKind;
use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
use ldc1614::{Address, Channel, ConfigError, DeviceConfig, Error, ErrorFlags, Ldc1614};

const ADDR: u8 = 0x2A;

fn read(reg: u8, value: u16) -> Transaction {
    Transaction::write_read(ADDR, vec![reg], value.to_be_bytes().to_vec())
}

fn write(reg: u8, value: u16) -> Transaction {
    let [m, l] = value.to_be_bytes();
    Transaction::write(ADDR, vec![reg, m, l])
}

fn ids_ok() -> Vec<Transaction> {
    vec![read(0x7E, 0x5449), read(0x7F, 0x3055)]
}

#[test]
fn init_writes_the_board_configuration_in_order() {
    let mut expected = ids_ok();
    expected.push(write(0x1A, 0x3601)); // CONFIG: asleep while configuring
    for ch in 0..4u8 {
        expected.push(write(0x08 + ch, 0x2000)); // RCOUNT
        expected.push(write(0x10 + ch, 0x000A)); // SETTLECOUNT
        expected.push(write(0x0C + ch, 0x0000)); // OFFSET
        expected.push(write(0x14 + ch, 0x1001)); // CLOCK_DIVIDERS: FIN_SEL 1, FREF_DIVIDER 1
        expected.push(write(0x1E + ch, 15 << 11)); // DRIVE_CURRENT: IDRIVE 15
    }
    expected.push(write(0x19, 0xF801)); // ERROR_CONFIG
    expected.push(write(0x1B, 0xC20C)); // MUX_CONFIG: autoscan 0-3, 3.3 MHz deglitch
    expected.push(write(0x1A, 0x1601)); // CONFIG: awake
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    dev.init(&DeviceConfig::BOARD).unwrap();
    dev.release().done();
}

#[test]
fn init_with_three_channel_sequence_and_internal_clock() {
    let mut config = DeviceConfig::BOARD;
    config.autoscan = Some(ldc1614::Sequence::Ch0To2);
    config.clock_source = ldc1614::ClockSource::Internal;
    config.deglitch = ldc1614::Deglitch::Mhz10;
    let mut expected = ids_ok();
    expected.push(write(0x1A, 0x3401));
    for ch in 0..4u8 {
        expected.extend([
            write(0x08 + ch, 0x2000),
            write(0x10 + ch, 0x000A),
            write(0x0C + ch, 0),
            write(0x14 + ch, 0x1001),
            write(0x1E + ch, 15 << 11),
        ]);
    }
    expected.extend([write(0x19, 0xF801), write(0x1B, 0x8000 | 0x2000 | 0x0208 | 0b101), write(0x1A, 0x1401)]);
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    dev.init(&config).unwrap();
    dev.release().done();
}

#[test]
fn wrong_device_id_is_an_error_and_nothing_is_written() {
    let expected = [read(0x7E, 0x5449), read(0x7F, 0x3054)];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    assert_eq!(dev.init(&DeviceConfig::BOARD), Err(Error::WrongDeviceId { found: 0x3054 }));
    dev.release().done();
}

#[test]
fn wrong_manufacturer_id_is_an_error() {
    let expected = [read(0x7E, 0xFFFF)];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    let err = dev.verify_ids().unwrap_err();
    assert_eq!(err, Error::WrongManufacturerId { found: 0xFFFF });
    let text = format!("{err}");
    assert!(text.contains("0xffff") && text.contains("0x5449"), "{text}");
    dev.release().done();
}

#[test]
fn invalid_configuration_touches_no_bus() {
    let mut config = DeviceConfig::BOARD;
    config.channels[1].rcount = 4;
    let mut dev = Ldc1614::new(Mock::new(&[]), Address::AddrLow);
    assert_eq!(dev.init(&config), Err(Error::Config(ConfigError::RcountTooSmall { channel: Channel::Ch1, value: 4 })));
    dev.release().done();
}

#[test]
fn reads_all_channels_with_flags_msb_first() {
    let expected = [
        read(0x00, 0x0123),
        read(0x01, 0x4567),
        read(0x02, 0x8FFF), // UR + code's top bits all ones
        read(0x03, 0xFFFF),
        read(0x04, 0x2000), // watchdog, code 0
        read(0x05, 0x0000),
        read(0x06, 0x5ABC), // OR + AE
        read(0x07, 0xDEF0),
    ];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    let r = dev.read_all().unwrap();
    assert_eq!(r[0].code, 0x0123_4567);
    assert!(r[0].flags.is_empty());
    assert_eq!(r[1].code, 0x0FFF_FFFF);
    assert_eq!(r[1].flags, ErrorFlags::UNDER_RANGE);
    assert_eq!(r[2].code, 0);
    assert_eq!(r[2].flags, ErrorFlags::WATCHDOG);
    assert_eq!(r[3].code, 0x0ABC_DEF0);
    assert_eq!(r[3].flags, ErrorFlags::OVER_RANGE.union(ErrorFlags::AMPLITUDE));
    dev.release().done();
}

#[test]
fn second_address_and_single_channel_read() {
    let expected = [
        Transaction::write_read(0x2B, vec![0x04], vec![0x00, 0x12]),
        Transaction::write_read(0x2B, vec![0x05], vec![0x34, 0x56]),
    ];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrHigh);
    assert_eq!(dev.address(), 0x2B);
    assert_eq!(dev.read_channel(Channel::Ch2).unwrap().code, 0x12_3456);
    dev.release().done();
}

#[test]
fn bus_errors_are_passed_through() {
    let expected = [read(0x00, 0x0001), read(0x01, 0).with_error(ErrorKind::Other)];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    assert_eq!(dev.read_all(), Err(Error::Bus(ErrorKind::Other)));
    dev.release().done();

    let expected =
        [read(0x7E, 0).with_error(ErrorKind::NoAcknowledge(embedded_hal::i2c::NoAcknowledgeSource::Address))];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    assert!(matches!(dev.init(&DeviceConfig::BOARD), Err(Error::Bus(ErrorKind::NoAcknowledge(_)))));
    dev.release().done();

    let expected = [write(0x1C, 0x8000).with_error(ErrorKind::ArbitrationLoss)];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    assert_eq!(dev.reset(), Err(Error::Bus(ErrorKind::ArbitrationLoss)));
    dev.release().done();
}

#[test]
fn status_and_sleep() {
    let expected = [read(0x18, 0x0048), write(0x1A, 0x3601)];
    let mut dev = Ldc1614::new(Mock::new(&expected), Address::AddrLow);
    let s = dev.status().unwrap();
    assert!(s.data_ready() && s.unread_conversion(Channel::Ch0) && !s.watchdog());
    dev.set_sleep(&DeviceConfig::BOARD, true).unwrap();
    dev.release().done();
}
