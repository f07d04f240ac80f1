//! Evaluation: error metrics and method-against-reference comparisons.

pub mod classes;
pub mod compare;
pub mod conformance;
pub mod images;
pub mod metrics;
