//! Batched grid forward and backward through time for the NCA (being built).
