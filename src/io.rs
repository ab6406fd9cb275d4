//! File output helpers shared by every layer.
//!
//! Every output file is written to a temporary file in the same directory and renamed into
//! place only when complete, so an interrupted or failed command never leaves a half-written
//! file that looks valid. A symlink, or a chain of them, is followed (the file at its end is
//! replaced); a device, FIFO or descriptor path (`/dev/null`, a pipe, `/dev/fd/3`) is written
//! in place; `-` and `/dev/stdout` write through the process's standard output itself, after
//! what was printed there (see [`stdout_holds_output`]).

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// An I/O failure, with the path involved.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// A file could not be read (missing, unreadable, a directory, ...).
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A file (or its temporary file) could not be created, written, synced or renamed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
}

impl IoError {
    /// [`IoError::Read`] of `path` (for `map_err`).
    pub fn read(path: &Path, source: std::io::Error) -> Self {
        IoError::Read {
            path: path.to_path_buf(),
            source,
        }
    }
    /// [`IoError::Write`] of `path` (for `map_err`).
    pub fn write(path: &Path, source: std::io::Error) -> Self {
        IoError::Write {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Longest file-name prefix (bytes) a temporary file takes from its target's name: file names
/// are limited to 255 bytes, and the dot, process id, counter and `.tmp` add up to 32.
const TEMP_NAME_PREFIX_BYTES: usize = 200;

/// The temporary file of `path`: hidden, in the same directory (so the rename stays on one
/// file system), named after the target but short enough for any target name the file
/// system accepts, and unique within the process (outputs are written in parallel).
fn temp_path_for(path: &Path) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let mut name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    if name.len() > TEMP_NAME_PREFIX_BYTES {
        let mut end = TEMP_NAME_PREFIX_BYTES;
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        name.truncate(end);
    }
    let tmp = format!(
        ".{name}.{}.{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    );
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

/// Symlinks followed at most (as the kernel's own limit): a longer chain is a loop.
const MAX_SYMLINK_HOPS: usize = 40;

/// `path` with every symlink of a chain followed (relative targets against the link's own
/// directory); the end may not exist yet (a dangling link names the file to create).
fn resolve_symlinks(path: &Path) -> std::io::Result<PathBuf> {
    let mut current = path.to_path_buf();
    for _ in 0..MAX_SYMLINK_HOPS {
        match fs::read_link(&current) {
            Ok(target) => {
                current = match current.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            Err(_) => return Ok(current),
        }
    }
    Err(std::io::Error::other(
        "too many levels of symbolic links (a loop?)",
    ))
}

/// Set once an output file has been written to standard output.
static STDOUT_HOLDS_OUTPUT: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// Whether an output file went to standard output (`-` or `/dev/stdout`): messages meant for
/// a person then go to stderr, so that the output stays what a program reading it expects.
pub fn stdout_holds_output() -> bool {
    STDOUT_HOLDS_OUTPUT.load(std::sync::atomic::Ordering::Relaxed)
}

/// The standard stream an output path means (`-`, `/dev/stdout`, `/dev/fd/1`,
/// `/proc/self/fd/1`: "standard output"; the same for standard error), if it is one: two
/// outputs to one stream would be interleaved.
pub fn standard_stream(path: &Path) -> Option<&'static str> {
    StdStream::of(path).map(|s| match s {
        StdStream::Out => "standard output",
        StdStream::Err => "standard error",
    })
}

/// An output path that means one of the process's standard streams.
#[derive(Debug, Clone, Copy)]
enum StdStream {
    Out,
    Err,
}

impl StdStream {
    fn of(path: &Path) -> Option<StdStream> {
        match path.to_str()? {
            "-" | "/dev/stdout" | "/dev/fd/1" | "/proc/self/fd/1" => Some(StdStream::Out),
            "/dev/stderr" | "/dev/fd/2" | "/proc/self/fd/2" => Some(StdStream::Err),
            _ => None,
        }
    }

    /// A duplicate of the stream's descriptor: it shares the stream's file position.
    fn file(self) -> std::io::Result<File> {
        use std::os::fd::AsFd;
        let fd = match self {
            StdStream::Out => {
                STDOUT_HOLDS_OUTPUT.store(true, std::sync::atomic::Ordering::Relaxed);
                std::io::stdout().flush()?;
                std::io::stdout().as_fd().try_clone_to_owned()?
            }
            StdStream::Err => std::io::stderr().as_fd().try_clone_to_owned()?,
        };
        Ok(File::from(fd))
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
    // Standard output (`-`, /dev/stdout) is written through the process's own descriptor,
    // after whatever was printed there before, whether it is a terminal, a pipe or a file.
    if let Some(stream) = StdStream::of(path) {
        let file = stream.file().map_err(|e| IoError::write(path, e))?;
        return write_in_place(path, file, fill);
    }
    // Other descriptors and devices (/dev/fd/3, /proc/self/fd/3, /dev/null) are written in
    // place: renaming over what such a link resolves to would take the file away from the
    // descriptor that holds it.
    let in_place = path.starts_with("/dev") || path.starts_with("/proc");
    // A chain of symlinks is followed to its end: the file it points to is replaced, not a link.
    let resolved = resolve_symlinks(path).map_err(|e| IoError::write(path, e))?;
    let path = if in_place { path } else { resolved.as_path() };
    check_file_name_length(path).map_err(E::from)?;
    if let Ok(m) = fs::metadata(path) {
        if m.is_dir() {
            return Err(E::from(IoError::write(
                path,
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a directory"),
            )));
        }
        if !m.is_file() || in_place {
            // A device or FIFO (/dev/stdout, /dev/null, a pipe): written in place. Renaming a
            // temporary file over it would replace the device node itself.
            let file = fs::OpenOptions::new()
                .write(true)
                .truncate(m.is_file())
                .open(path)
                .map_err(|e| IoError::write(path, e))?;
            return write_in_place(path, file, fill);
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

/// Fill an output that cannot be staged (a stream or a device) directly; nothing to commit.
fn write_in_place<E, F>(path: &Path, file: File, fill: F) -> Result<StagedFile, E>
where
    E: From<IoError>,
    F: FnOnce(&mut BufWriter<File>) -> Result<(), E>,
{
    let mut writer = BufWriter::new(file);
    fill(&mut writer)?;
    writer
        .flush()
        .map_err(|e| E::from(IoError::write(path, e)))?;
    Ok(StagedFile {
        tmp: None,
        path: path.to_path_buf(),
    })
}

/// Longest file name (bytes) an output may have: the limit of Linux file systems (NAME_MAX).
pub const MAX_FILE_NAME_BYTES: usize = 255;

/// A file name the file system would refuse only at the final rename (after other outputs
/// of the command are in place) is refused before anything is written.
pub fn check_file_name_length(path: &Path) -> Result<(), IoError> {
    match path.file_name() {
        Some(name) if name.len() > MAX_FILE_NAME_BYTES => Err(IoError::write(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "file name of {} bytes (at most {MAX_FILE_NAME_BYTES})",
                    name.len()
                ),
            ),
        )),
        _ => Ok(()),
    }
}

/// Check, before any work, that `path` can be an output file: not a directory, in an existing
/// directory, with a file name the file system accepts. Nothing is created. (Permissions and
/// free space are found when writing.)
pub fn check_output_path(path: &Path) -> Result<(), IoError> {
    let err = |kind, msg: &str| Err(IoError::write(path, std::io::Error::new(kind, msg)));
    if path.as_os_str().is_empty() {
        return err(std::io::ErrorKind::InvalidInput, "empty path");
    }
    check_file_name_length(path)?;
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
    let is_file = fs::metadata(path).is_ok_and(|m| m.is_file());
    if is_file {
        return fs::read(path).map_err(|e| IoError::read(path, e));
    }
    // A pipe or a device (/dev/stdin, `<(...)`) has no size and may never end (/dev/zero):
    // read it up to a bound instead of until memory runs out.
    use std::io::Read;
    let file = File::open(path).map_err(|e| IoError::read(path, e))?;
    let mut bytes = Vec::new();
    file.take(MAX_STREAM_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| IoError::read(path, e))?;
    if bytes.len() as u64 > MAX_STREAM_BYTES {
        return Err(IoError::read(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "a pipe or device longer than {} MiB (endless?); save it to a file first",
                    MAX_STREAM_BYTES >> 20
                ),
            ),
        ));
    }
    Ok(bytes)
}

/// Most bytes read from an input that is a pipe or a device rather than a file.
pub const MAX_STREAM_BYTES: u64 = 256 << 20;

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

    /// Review finding (session 13): an output whose name was near the 255-byte limit failed,
    /// because its temporary file's name was longer than the limit.
    #[test]
    fn a_target_name_at_the_length_limit_is_written() {
        let dir = std::env::temp_dir().join(format!("vtinv-io-long-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        // 255 bytes, with multi-byte characters across the truncation point.
        let name = format!("{}{}.json", "é".repeat(101), "x".repeat(48));
        assert_eq!(name.len(), 255);
        let target = dir.join(&name);
        write_bytes_atomic(&target, b"whole").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"whole");
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            1,
            "temporary file left"
        );
        let (a, b) = (temp_path_for(&target), temp_path_for(&target));
        assert_ne!(a, b, "two temporary files of one target share a name");
        assert!(a.file_name().unwrap().len() <= 255);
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
