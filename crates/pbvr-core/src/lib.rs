//! pbvr-core: particle-based volume rendering of scalar fields on tetrahedral
//! meshes, after the paper's pipeline: load (`io`) → prepare (`mesh`, per-cell
//! volumes and opacity) → sample → project → resolve. No GPU dependency.

pub mod error;
pub mod gen;
pub mod mesh;
pub mod scene;

pub use error::{Error, Result};
pub use mesh::{Field, Location, Mesh};
pub use scene::Scene;
