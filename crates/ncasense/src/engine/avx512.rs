//! AVX-512 kernels (being written).
pub(crate) use super::portable::{gemm, gemm_tn_acc, perceive, scatter};
