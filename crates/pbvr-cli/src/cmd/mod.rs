//! One module per subcommand.

pub mod compare;
pub mod gen;
pub mod info;
