//! pbvr-core: particle-based volume rendering of scalar fields on tetrahedral
//! meshes, after the paper's pipeline: load ([`io`]) → prepare (per-cell
//! volumes, opacity bounds and counts: the plan) → sample (folding,
//! interpolation, rejection) → project and splat (the subpixel z-buffer) →
//! resolve (pixels, ensembles, ζ). No GPU dependency: the per-particle rules
//! are `pbvr-kernels`' (shared with the GPU backend), backends plug in through
//! [`backend::Backend`], and a [`Frame`] is the reusable frame loop every front
//! end drives.
//!
//! For a program that holds a mesh:
//! ```no_run
//! # fn main() -> pbvr_core::Result<()> {
//! use pbvr_core::{MeshArrays, Scene};
//! let arrays = MeshArrays::tetrahedra(
//!     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
//!     vec![[0, 1, 2, 3]],
//! )
//! .with_point_field("f", 1, vec![0.0, 1.0, 2.0, 3.0]);
//! let mesh = pbvr_core::from_arrays(arrays)?.mesh;
//! let scene = Scene::parse(r#"{"field": "f",
//!     "camera": {"position": [3, 2, 4], "focal_point": [0.25, 0.25, 0.25], "view_angle": 30},
//!     "image": {"width": 64, "height": 48},
//!     "transfer_function": {"range": [0, 3], "colormap": "Viridis (matplotlib)",
//!        "opacity_points": [0, 0.1, 3, 0.9], "unit_distance": 0.1}}"#, std::path::Path::new("."))?;
//! let (picture, stats) = pbvr_core::render(&mesh, &scene, &Default::default())?;
//! # Ok(()) }
//! ```

#![deny(missing_docs)]
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too
#![allow(clippy::needless_range_loop)] // xyz loops index several arrays at once

pub mod backend;
pub mod bench;
pub mod compare;
pub mod derive;
pub mod generate;
pub mod io;
pub mod limits;
pub mod movie;
pub mod raycast;
pub mod scene;
pub mod series;

mod error;
mod frame;
mod mesh;
mod picture;
mod prepare;
mod render;
mod resolve;
mod sample;
mod splat;
mod stats;
mod superimpose;

pub use error::{Error, Result};
pub use frame::{color_lut, scene_visible_volume, weight_lut, Frame};
pub use io::raw::{RawField as FieldArray, RawMesh as MeshArrays};
pub use io::{from_arrays, load, LoadReport, Loaded};
pub use mesh::{paraview_component_name, signed_volume, Aabb, Field, Location, Mesh, CELL_ID_FIELD};
pub use picture::Picture;
pub use prepare::Control;
pub use render::{render, with_threads, RenderOptions};
pub use scene::camera::{Camera, Projection};
pub use scene::overrides::Overrides;
pub use scene::tf::TransferFunction;
pub use scene::{Mode, PbvrSettings, Scene};
pub use stats::{FrameAllocs, RenderStats, StageTimes};
pub use superimpose::{density_factor, REMAINDER};
