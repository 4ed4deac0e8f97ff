//! The hardware link: wire protocol, serial port, simulated board, live sensing (being built).
