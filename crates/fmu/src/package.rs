//! `wmra fmu`: the two `.fmu` archives — `modelDescription.xml`, the binary under
//! `binaries/linux64/`, the model file under `resources/` — written next to each other.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use wmra_model::chain::Chain;

use crate::description::{model_description, Kind};
use crate::unit::MODEL_RESOURCE;

/// The shared library cargo builds from this crate.
pub const LIBRARY: &str = "libwmra_fmu.so";

/// What kept an FMU from being written.
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    /// Reading the binary or writing the archive.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// No binary where it was looked for.
    #[error(
        "no {LIBRARY} at {0}: build it with `cargo build --release -p wmra-fmu` (or pass --lib)"
    )]
    NoLibrary(String),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> PackageError + '_ {
    move |e| PackageError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn zip_err(path: &Path) -> impl Fn(zip::result::ZipError) -> PackageError + '_ {
    move |e| PackageError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The binary built beside the executable `exe` (`target/<profile>/libwmra_fmu.so`, or its
/// `deps/`), the newer when both are there.
pub fn library_beside(exe: &Path) -> Result<PathBuf, PackageError> {
    let dir = exe.parent().unwrap_or(Path::new("."));
    let found = [dir.join(LIBRARY), dir.join("deps").join(LIBRARY)]
        .into_iter()
        .filter_map(|p| {
            let t = std::fs::metadata(&p).and_then(|m| m.modified()).ok()?;
            Some((t, p))
        })
        .max_by_key(|(t, _)| *t)
        .map(|(_, p)| p);
    found.ok_or_else(|| PackageError::NoLibrary(dir.display().to_string()))
}

/// Write `wmra_plant.fmu` and `wmra_closed_loop.fmu` into `out` (created if missing) with the
/// binary `lib`, on `chain` read from `model_text` (the file packed as the unit's resource).
pub fn write_fmus(
    out: &Path,
    lib: &Path,
    chain: &Chain,
    model_text: &str,
) -> Result<Vec<PathBuf>, PackageError> {
    let binary = std::fs::read(lib).map_err(io(lib))?;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut written = Vec::new();
    for kind in Kind::ALL {
        let id = kind.identifier();
        let path = out.join(format!("{id}.fmu"));
        let tmp = out.join(format!(".{id}.fmu.partial"));
        let file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        let mut z = zip::ZipWriter::new(std::io::BufWriter::new(file));
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .unix_permissions(0o644);
        let xml = model_description(kind, chain, model_text);
        let entries: [(String, &[u8], u32); 3] = [
            ("modelDescription.xml".to_string(), xml.as_bytes(), 0o644),
            (format!("binaries/linux64/{id}.so"), &binary, 0o755),
            (
                format!("resources/{MODEL_RESOURCE}"),
                model_text.as_bytes(),
                0o644,
            ),
        ];
        for (name, bytes, mode) in entries {
            z.start_file(name, opts.unix_permissions(mode))
                .map_err(zip_err(&tmp))?;
            z.write_all(bytes).map_err(io(&tmp))?;
        }
        let w = z.finish().map_err(zip_err(&tmp))?;
        let f = w.into_inner().map_err(|e| io(&tmp)(e.into_error()))?;
        f.sync_all().map_err(io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(io(&path))?;
        written.push(path);
    }
    Ok(written)
}
