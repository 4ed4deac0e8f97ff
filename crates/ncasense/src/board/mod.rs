//! The sensor board: geometry, objects, physics twin, LDC1614 codes, calibration (being built).
