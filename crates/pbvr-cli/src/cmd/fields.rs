//! The field flags `pbvr render` and `pbvr movie` share: which field to draw, colour by or take
//! the opacity from, and derived fields by expression (docs/scene.md), applied to a scene.

use anyhow::Result;
use pbvr_core::scene::SceneSpec;

/// `--field`, `--color-field`, `--opacity-field`, `--derive`.
#[derive(clap::Args)]
pub struct FieldArgs {
    /// Field to draw (overrides the scene's; default: the first point field).
    /// Vector fields give NAME_magnitude and NAME_0.. (ParaView's NAME_Magnitude, NAME_X.. too).
    #[arg(long)]
    pub field: Option<String>,
    /// Colour by this field (the scene's `color_field`; the opacity stays with `--field`'s). The
    /// scene's range and colours stay in the units it gives them: a colour field of other units
    /// wants its range too.
    #[arg(long, value_name = "NAME")]
    pub color_field: Option<String>,
    /// Take the opacity (where particles are) from this field (the scene's `opacity_field`).
    #[arg(long, value_name = "NAME")]
    pub opacity_field: Option<String>,
    /// A derived field NAME=EXPRESSION (repeatable; added to the scene's `derived_fields`,
    /// replacing one of the same name): draw it with `--field NAME`.
    #[arg(long, value_name = "NAME=EXPR")]
    pub derive: Vec<String>,
}

impl FieldArgs {
    /// Sets the fields in `spec` and adds the derived ones (their syntax checked).
    pub fn apply(&self, spec: &mut SceneSpec) -> Result<()> {
        if let Some(f) = &self.field {
            spec.field = Some(f.clone());
        }
        if let Some(c) = &self.color_field {
            spec.color_field = Some(c.clone());
        }
        if let Some(o) = &self.opacity_field {
            spec.opacity_field = Some(o.clone());
        }
        for d in &self.derive {
            let (name, text) = pbvr_core::derive::parse_assignment(d)?;
            pbvr_core::derive::parse(&text)
                .map_err(|p| pbvr_core::derive::derived_err(&name, format!("at character {}: {}", p.at, p.message)))?;
            spec.derived_fields.retain(|(n, _)| n != &name);
            spec.derived_fields.push((name, text));
        }
        Ok(())
    }
}
