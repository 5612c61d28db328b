//! The one drawing style of the plant's figures (the time-distance diagram and the
//! sweep plots): the embedded font, the image size, and the correction for where
//! plotters' rasteriser puts centred text.
//!
//! Text is rendered with DejaVu Sans embedded in the binary (`assets/`, Bitstream
//! Vera licence) through plotters' `ab_glyph` feature, so no system font or
//! fontconfig is needed.

use std::sync::OnceLock;

use anyhow::{Result, bail};
use plotters::style::{FontStyle, register_font};

/// Image size in pixels (PNG) and user units (SVG).
pub const SIZE: (u32, u32) = (1600, 1000);

/// The family name the embedded font is registered under; it is also plotters'
/// default family, so every text element uses it.
pub const FONT: &str = "sans-serif";
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Register the embedded font under plotters' default family, once per process;
/// every figure of the plant draws its text with it.
pub fn register_embedded_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok =
        *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, DEJAVU_SANS).is_ok());
    if !ok {
        bail!("the embedded font assets/DejaVuSans.ttf could not be parsed");
    }
    Ok(())
}

/// plotters' ab_glyph rasteriser draws a vertically centred label about 0.27 em above
/// its anchor (the SVG backend does not); this moves the anchor down to match.
pub fn raster_shift(px: u32) -> i32 {
    (0.27 * f64::from(px)).round() as i32
}
