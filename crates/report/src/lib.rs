//! `wmra-report`: the paper's figures 4-12 and the numbers behind its claims, as PNG and SVG
//! files and a Markdown page, from data handed in. Pure: this crate runs no co-simulation and
//! plans nothing; the `wmra report` command gathers the data (workspace maps, plans, recorded
//! runs) and calls [`write`].
//!
//! Modules:
//! - [`data`]: the input ([`Report`]: workspace maps, the Pos1/Pos2 checks, one [`Scenario`]
//!   per motion with its plan and co-simulation, the track-vs-fixed-base [`Comparison`]).
//! - [`numbers`]: every number on the page (peaks, areas, volumes, ratios), also written as
//!   `numbers.json`.
//! - [`figures`]: the plots (plotters, bitmap and SVG backends, one drawing code for both).
//! - [`page`]: `report.md`, which embeds the PNGs and links the SVGs.
//! - [`font`]: the embedded DejaVu Sans that the figures' text is drawn with.

use std::path::{Path, PathBuf};

pub mod data;
pub mod figures;
pub mod font;
pub mod numbers;
pub mod page;

pub use data::{
    Comparison, CornerRun, Future, Param, PointCheck, ReachRow, Report, Scenario, SimRun, Trace,
    Workspace,
};
pub use numbers::Numbers;

/// Name of the page in the output folder.
pub const PAGE: &str = "report.md";
/// Name of the numbers file in the output folder.
pub const NUMBERS: &str = "numbers.json";

/// Why the report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The data handed in is inconsistent.
    #[error("report input {what}: {message}")]
    Input {
        /// Which part.
        what: String,
        /// What is wrong with it.
        message: String,
    },
    /// Plotters failed on a figure.
    #[error("figure {file}: {message}")]
    Plot {
        /// The file being drawn.
        file: String,
        /// Plotters' error.
        message: String,
    },
    /// A file could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The embedded font did not load.
    #[error("font: {0}")]
    Font(String),
    /// numbers.json could not be serialised.
    #[error("numbers.json: {0}")]
    Json(#[from] serde_json::Error),
}

/// What [`write`] produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// Every file written, in order (figures, then the numbers, then the page).
    pub files: Vec<PathBuf>,
    /// The numbers of the page.
    pub numbers: Numbers,
}

/// How many steps [`write`] reports to its progress callback.
pub fn steps(report: &Report) -> usize {
    figures::list(report).len() + 1
}

/// Write every figure (PNG and SVG), `numbers.json` and `report.md` into `dir` (created if
/// missing). `progress` is called after each step with a short description of it.
pub fn write(
    dir: &Path,
    report: &Report,
    progress: &mut dyn FnMut(&str),
) -> Result<Written, ReportError> {
    report.validate()?;
    font::register()?;
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    let list = figures::list(report);
    for (stem, caption) in &list {
        files.extend(figures::render(dir, report, stem, caption)?);
        progress(stem);
    }
    let numbers = Numbers::of(report);
    let json = serde_json::to_string_pretty(&numbers)?;
    let numbers_path = dir.join(NUMBERS);
    write_file(&numbers_path, json.as_bytes())?;
    files.push(numbers_path);
    let md = page::markdown(report, &numbers, &list);
    let page_path = dir.join(PAGE);
    write_file(&page_path, md.as_bytes())?;
    files.push(page_path);
    progress(PAGE);
    Ok(Written { files, numbers })
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    std::fs::write(path, bytes).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}
