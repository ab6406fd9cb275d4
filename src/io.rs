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
            return writer.flush().map_err(|e| E::from(IoError::write(path, e)));
        }
    }
    let tmp = temp_path_for(path);
    let file = File::create(&tmp).map_err(|e| IoError::write(path, e))?;
    let mut writer = BufWriter::new(file);
    let result = fill(&mut writer).and_then(|()| {
        writer.flush().map_err(|e| IoError::write(path, e))?;
        writer
            .get_ref()
            .sync_all()
            .map_err(|e| IoError::write(path, e))?;
        Ok(())
    });
    drop(writer);
    match result {
        Ok(()) => fs::rename(&tmp, path).map_err(|e| {
            let _ = fs::remove_file(&tmp);
            E::from(IoError::write(path, e))
        }),
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            Err(e)
        }
    }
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
    write_atomic(path, |w| {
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
}
