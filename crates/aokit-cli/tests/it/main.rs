//! The command line's end-to-end tests, as one test binary (one link instead of one per file):
//! each module is one subject.

mod batch;
mod cli;
mod report;
mod texture;
mod writers;
