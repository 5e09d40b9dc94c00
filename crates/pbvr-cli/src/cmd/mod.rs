//! One module per subcommand.

pub mod gen;
