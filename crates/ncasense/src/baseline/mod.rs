//! The centralized CNN baseline of SPEC §4 (being built).
