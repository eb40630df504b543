//! Any file, whatever its format: read whole within bounds (size, opening bytes, text),
//! written atomically, and the temporaries of a writer that died removed. The bottom of the
//! house: every module that reads or writes a file stands on it, and it stands on nothing.

use std::io::{Read, Write};
use std::path::Path;

/// What an input file must look like before it is read whole: at most `limit` bytes, opening
/// with `magic` (where its format has one), and without NUL bytes when it is `text`. Checked
/// as it is read, so `/dev/zero`, a FIFO or the wrong file is refused after its first bytes
/// instead of filling the memory.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    pub limit: u64,
    pub magic: &'a [u8],
    pub text: bool,
    /// What the file should be, for the messages ("a LAMMPS data file").
    pub kind: &'a str,
}

/// Reads the file at `path` as `input` says (its error, of kind `InvalidData` or
/// `FileTooLarge`, says what is wrong and where).
pub fn read_input(path: &Path, input: Input<'_>) -> std::io::Result<Vec<u8>> {
    use std::io::{Error, ErrorKind};
    let mut file = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    let mut chunk = vec![0u8; 1 << 16];
    loop {
        let n = match file.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        let at = bytes.len();
        bytes.extend_from_slice(&chunk[..n]);
        // (leading blank lines are the parser's to judge; the opening is checked after them)
        let lead = bytes.iter().take_while(|b| b.is_ascii_whitespace()).count();
        let opening = (bytes.len() - lead).min(input.magic.len());
        if bytes[lead..lead + opening] != input.magic[..opening] {
            return Err(Error::new(
                ErrorKind::InvalidData,
                format!(
                    "not {}: bad magic (expected '{}' at the start, line 1)",
                    input.kind,
                    String::from_utf8_lossy(input.magic)
                ),
            ));
        }
        if input.text
            && let Some(k) = chunk[..n].iter().position(|&b| b == 0)
        {
            let line = 1 + bytes[..at + k].iter().filter(|&&b| b == b'\n').count();
            return Err(Error::new(
                ErrorKind::InvalidData,
                format!(
                    "not {}: a NUL byte at line {line} (binary data, or a device such as /dev/zero)",
                    input.kind
                ),
            ));
        }
        if bytes.len() as u64 > input.limit {
            return Err(Error::new(
                ErrorKind::FileTooLarge,
                format!(
                    "more than {} MB: too large for {}",
                    input.limit / 1_000_000,
                    input.kind
                ),
            ));
        }
    }
    Ok(bytes)
}

/// `bytes` as UTF-8 text, or the line and column (from 1) of the first byte that is not.
pub fn utf8_text(bytes: Vec<u8>) -> Result<String, (usize, usize)> {
    String::from_utf8(bytes).map_err(|e| {
        let bad = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..bad];
        let line_start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |k| k + 1);
        let line = 1 + before.iter().filter(|&&b| b == b'\n').count();
        (line, bad - line_start + 1)
    })
}

/// Write `bytes` to `path` atomically: a temporary file beside it, fsync, rename. A failure
/// leaves any previous file untouched and no partial file behind.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomically_with(path, |f| f.write_all(bytes))
}

/// [`write_atomically`] with the contents written by `write` into the temporary file (which
/// it may seek in), so that a large file need not be held in memory whole.
pub fn write_atomically_with(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        write(&mut f)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Removes the temporary files [`write_atomically`] left in `dir` when a process died while
/// writing (`.NAME.PID.tmp` of a process no longer running); returns the files removed.
pub fn remove_stale_temporaries(dir: &Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(removed);
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix('.')
            .and_then(|n| n.strip_suffix(".tmp"))
            .and_then(|n| n.rsplit_once('.'))
            .and_then(|(_, pid)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !process_alive(pid) {
            std::fs::remove_file(entry.path())?;
            removed.push(entry.path());
        }
    }
    Ok(removed)
}

/// Whether process `pid` exists (signal 0 checks without sending anything).
fn process_alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: kill with signal 0 only checks that the process exists and may be signalled.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}
