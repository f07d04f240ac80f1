//! Evaluation: error metrics and method-against-reference comparisons.

pub mod compare;
pub mod metrics;
