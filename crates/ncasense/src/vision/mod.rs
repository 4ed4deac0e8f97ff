//! Camera ground truth: the contact face's centre from a photo, in board millimetres (being built).
