//! The pool trainer: sample pool, Adam, losses (being built).
