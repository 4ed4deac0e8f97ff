//! Data sets: on-disk format, kit import, split, generation (being built).
