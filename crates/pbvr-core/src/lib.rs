//! pbvr-core: particle-based volume rendering of scalar fields on tetrahedral
//! meshes, after the paper's pipeline: load (`io`) → prepare (`mesh`, per-cell
//! volumes and opacity) → sample → project → resolve. No GPU dependency.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too
#![allow(clippy::needless_range_loop)] // xyz loops index several arrays at once
pub mod bench;
pub mod compare;
pub mod error;
pub mod gen;
pub mod io;
pub mod mesh;
pub mod picture;
pub mod prepare;
pub mod raycast;
pub mod render;
pub mod resolve;
pub mod rng;
pub mod sample;
pub mod scene;
pub mod splat;
pub mod superimpose;

pub use error::{Error, Result};
pub use mesh::{Field, Location, Mesh};
pub use picture::Picture;
pub use render::{render, RenderOptions, RenderStats};
pub use scene::Scene;
