//! The one font of the figures: DejaVu Sans (Bitstream Vera licence, `assets/LICENSE-DejaVu.txt`),
//! embedded in the binary and registered with plotters' `ab_glyph` backend, which loads no
//! system fonts.

use std::sync::OnceLock;

use plotters::style::FontStyle;

use crate::ReportError;

/// The family name every figure asks for.
pub const FAMILY: &str = "sans-serif";

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();

/// Register the font (once per process; later calls return the first outcome).
pub fn register() -> Result<(), ReportError> {
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS)
                .map_err(|_| "the embedded DejaVuSans.ttf did not parse".to_string())
        })
        .clone()
        .map_err(ReportError::Font)
}
