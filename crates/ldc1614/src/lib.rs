//! # ldc1614: a `no_std` embedded-hal 1.0 driver for the TI LDC1614 (being built)
#![no_std]
