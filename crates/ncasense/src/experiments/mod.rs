//! The paper's experimental protocols and their statistics (being built).
