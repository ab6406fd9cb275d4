//! File output helpers shared by every layer.
//!
//! Every output file is written to a temporary file in the same directory and renamed into
//! place only when complete, so an interrupted or failed command never leaves a half-written
//! file that looks valid. A symlink is followed (its target is replaced); a device or FIFO
//! (`/dev/stdout`, a pipe) is written in place.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// An I/O failure, with the path involved.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl IoError {
    pub fn read(path: &Path, source: std::io::Error) -> Self {
        IoError::Read {
            path: path.to_path_buf(),
            source,
        }
    }
    pub fn write(path: &Path, source: std::io::Error) -> Self {
        IoError::Write {
            path: path.to_path_buf(),
            source,
        }
    }
}

fn temp_path_for(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    let tmp = format!(".{name}.{}.tmp", std::process::id());
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(tmp),
        _ => PathBuf::from(tmp),
    }
}

/// An output written to its temporary file but not yet in place: [`StagedFile::commit`]
/// renames it over its path; dropping it uncommitted removes the temporary file and leaves the
/// path untouched (a file that existed before keeps its contents). A device or FIFO target is
/// written in place when staged (it cannot be renamed over), so committing it does nothing.
#[derive(Debug)]
pub struct StagedFile {
    /// The temporary file; `None` once committed, or for a target written in place.
    tmp: Option<PathBuf>,
    /// The file the output replaces (a symlink resolved to its target).
    path: PathBuf,
}

impl StagedFile {
    /// The file this output goes to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rename the temporary file into place.
    pub fn commit(mut self) -> Result<(), IoError> {
        match self.tmp.take() {
            Some(tmp) => fs::rename(&tmp, &self.path).map_err(|e| {
                let _ = fs::remove_file(&tmp);
                IoError::write(&self.path, e)
            }),
            None => Ok(()),
        }
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if let Some(tmp) = self.tmp.take() {
            let _ = fs::remove_file(tmp);
        }
    }
}

/// Write a file atomically: `fill` writes into a buffered temporary file, which is flushed,
/// synced and renamed to `path` only if `fill` succeeds. On any error the temporary file is
/// removed and `path` is left untouched.
///
/// `fill` may return any error type convertible from [`IoError`]; I/O errors inside `fill`
/// should be mapped with [`IoError::write`].
pub fn write_atomic<E, F>(path: &Path, fill: F) -> Result<(), E>
where
    E: From<IoError>,
    F: FnOnce(&mut BufWriter<File>) -> Result<(), E>,
{
    write_staged(path, fill)?.commit().map_err(E::from)
}

/// Write a file as [`write_atomic`] does but stop before the rename: the complete, synced
/// temporary file is returned as a [`StagedFile`] to commit once every output of a command is
/// ready. On any error nothing is left behind and `path` is untouched.
pub fn write_staged<E, F>(path: &Path, fill: F) -> Result<StagedFile, E>
where
    E: From<IoError>,
    F: FnOnce(&mut BufWriter<File>) -> Result<(), E>,
{
    // A symlink is followed: the file it points to is replaced, not the link.
    let resolved;
    let path = match fs::read_link(path) {
        Ok(target) => {
            resolved = match path.parent() {
                Some(dir) if target.is_relative() => dir.join(target),
                _ => target,
            };
            resolved.as_path()
        }
        Err(_) => path,
    };
    if let Ok(m) = fs::metadata(path) {
        if m.is_dir() {
            return Err(E::from(IoError::write(
                path,
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a directory"),
            )));
        }
        if !m.is_file() {
            // A device or FIFO (/dev/stdout, /dev/null, a pipe): written in place. Renaming a
            // temporary file over it would replace the device node itself.
            let file = fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(|e| IoError::write(path, e))?;
            let mut writer = BufWriter::new(file);
            fill(&mut writer)?;
            writer
                .flush()
                .map_err(|e| E::from(IoError::write(path, e)))?;
            return Ok(StagedFile {
                tmp: None,
                path: path.to_path_buf(),
            });
        }
    }
    let tmp = temp_path_for(path);
    let file = File::create(&tmp).map_err(|e| IoError::write(path, e))?;
    // From here on, dropping `staged` (any early return) removes the temporary file.
    let staged = StagedFile {
        tmp: Some(tmp),
        path: path.to_path_buf(),
    };
    let mut writer = BufWriter::new(file);
    fill(&mut writer)?;
    writer.flush().map_err(|e| IoError::write(path, e))?;
    writer
        .get_ref()
        .sync_all()
        .map_err(|e| IoError::write(path, e))?;
    drop(writer);
    Ok(staged)
}

/// Check, before any work, that `path` can be an output file: not a directory, in an existing
/// directory. Nothing is created. (Permissions and free space are found when writing.)
pub fn check_output_path(path: &Path) -> Result<(), IoError> {
    let err = |kind, msg: &str| Err(IoError::write(path, std::io::Error::new(kind, msg)));
    if path.as_os_str().is_empty() {
        return err(std::io::ErrorKind::InvalidInput, "empty path");
    }
    if path.is_dir() {
        return err(std::io::ErrorKind::InvalidInput, "is a directory");
    }
    let parent = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        let what = if parent.exists() {
            "is not a directory"
        } else {
            "does not exist"
        };
        return err(
            std::io::ErrorKind::NotFound,
            &format!("directory {} {what}", parent.display()),
        );
    }
    Ok(())
}

/// Write a whole byte buffer atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    write_bytes_staged(path, bytes)?.commit()
}

/// Stage a whole byte buffer (see [`write_staged`]).
pub fn write_bytes_staged(path: &Path, bytes: &[u8]) -> Result<StagedFile, IoError> {
    write_staged(path, |w| {
        w.write_all(bytes).map_err(|e| IoError::write(path, e))
    })
}

/// Read a whole file, with the path in the error.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, IoError> {
    if path.is_dir() {
        return Err(IoError::read(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a directory"),
        ));
    }
    fs::read(path).map_err(|e| IoError::read(path, e))
}

/// Read a whole text file, with the path in the error.
pub fn read_text(path: &Path) -> Result<String, IoError> {
    let bytes = read_bytes(path)?;
    String::from_utf8(bytes).map_err(|_| {
        IoError::read(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_fill_leaves_no_file() {
        let dir = std::env::temp_dir().join(format!("vtinv-io-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let target = dir.join("out.txt");
        let r: Result<(), IoError> = write_atomic(&target, |w| {
            w.write_all(b"partial")
                .map_err(|e| IoError::write(&target, e))?;
            Err(IoError::write(
                &target,
                std::io::Error::other("simulated failure"),
            ))
        });
        assert!(r.is_err());
        assert!(!target.exists());
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            0,
            "temporary file left behind"
        );
        write_bytes_atomic(&target, b"whole").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"whole");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_uncommitted_staged_file_leaves_the_old_file() {
        let dir = std::env::temp_dir().join(format!("vtinv-io-staged-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let target = dir.join("out.txt");
        fs::write(&target, b"old").unwrap();
        let staged = write_staged::<IoError, _>(&target, |w| {
            w.write_all(b"new").map_err(|e| IoError::write(&target, e))
        })
        .unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"old", "replaced before commit");
        drop(staged);
        assert_eq!(fs::read(&target).unwrap(), b"old");
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            1,
            "temporary file left"
        );
        write_staged::<IoError, _>(&target, |w| {
            w.write_all(b"new").map_err(|e| IoError::write(&target, e))
        })
        .unwrap()
        .commit()
        .unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"new");
        fs::remove_dir_all(&dir).unwrap();
    }
}
