//! Writing result files whole or not at all.
//!
//! Every file is written to a temporary sibling (`.NAME.tmp-PID`) and renamed over its final
//! name once complete, so a reader never sees half a file and an interrupted run leaves either
//! the old file or the new one.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot create output directory {path}: {message}")]
    CreateDir { path: String, message: String },
    #[error("cannot write {path}: {message}")]
    Write { path: String, message: String },
}

/// Creates `dir` (and its parents) and checks that files can be created in it.
pub fn prepare_dir(dir: &Path) -> Result<(), OutputError> {
    let err = |e: std::io::Error| OutputError::CreateDir {
        path: dir.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    let probe = dir.join(format!(".beliefsteer-write-test-{}", std::process::id()));
    std::fs::File::create(&probe).map_err(err)?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The temporary sibling that `path` is written through.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes `bytes` to `path` atomically (temporary file, sync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let err = |e: std::io::Error| OutputError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}

/// Runs `write` against the temporary sibling of `path`, then renames it into place; on any
/// error the temporary file is removed and `path` is left untouched.
pub fn commit_with<E: std::fmt::Display>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let out = write(&tmp)
        .map_err(|e| e.to_string())
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    if let Err(message) = out {
        let _ = std::fs::remove_file(&tmp);
        return Err(OutputError::Write {
            path: path.display().to_string(),
            message,
        });
    }
    Ok(())
}
