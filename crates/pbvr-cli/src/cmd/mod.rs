//! One module per subcommand.

pub mod backend;
pub mod bench;
pub mod compare;
pub mod converge;
pub mod demo;
pub mod fields;
pub mod frames;
pub mod generate;
pub mod gpu;
pub mod info;
pub mod movie;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod overrides;
pub mod partition;
pub mod progress;
pub mod render;
