//! Figures, GIFs and the report file (being built).
