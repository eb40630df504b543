//! Framed binary files: an 8-byte magic, a format version, the payload length and its CRC-32,
//! then the payload (MessagePack). Every mstz binary file (snapshots, checkpoints) uses it,
//! so truncation, a foreign file, another version and flipped bits are all caught before
//! anything is decoded.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

/// Bytes before the payload: magic (8), version (4), length (8), CRC-32 (4).
pub const HEADER_LEN: usize = 24;

/// Why a framed file was refused; the caller adds the path.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum FrameError {
    #[error("not a {kind} file (bad magic bytes)")]
    Magic { kind: &'static str },
    #[error("{kind} format version {found}, this mstz reads version {expected}")]
    Version {
        kind: &'static str,
        found: u32,
        expected: u32,
    },
    #[error("{}", length_text(*expected, *found))]
    Length { expected: u64, found: u64 },
    #[error("truncated: {found} bytes, shorter than the {HEADER_LEN}-byte header")]
    Header { found: u64 },
    #[error(
        "checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupt"
    )]
    Checksum { stored: u32, computed: u32 },
}

/// What a payload of `found` bytes where the header says `expected` is: cut short, or with
/// bytes after it.
fn length_text(expected: u64, found: u64) -> String {
    if found < expected {
        format!("truncated: the header says {expected} payload bytes, the file holds {found}")
    } else {
        format!(
            "{} bytes of trailing data after the {expected}-byte payload (the file was appended to or padded)",
            found - expected
        )
    }
}

/// Errors reading or writing a framed file; each names it.
#[derive(Debug, Error)]
pub enum FileError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Frame { path: String, source: FrameError },
    #[error("{path}: {message}")]
    Decode { path: String, message: String },
}

impl FileError {
    /// The error without the path (for messages that name the file themselves).
    pub fn reason(&self) -> String {
        match self {
            FileError::Io { source, .. } => source.to_string(),
            FileError::Frame { source, .. } => source.to_string(),
            FileError::Decode { message, .. } => message.clone(),
        }
    }
}

/// Encodes `value` (MessagePack, named fields) and writes it framed to `path` atomically.
pub fn save<T: Serialize>(
    path: &Path,
    magic: &[u8; 8],
    version: u32,
    value: &T,
) -> Result<(), FileError> {
    let p = || path.display().to_string();
    let mut encode_error = None;
    let written = crate::files::write_atomically_with(path, |file| {
        use std::io::{Seek, SeekFrom, Write};
        // the header's length and CRC are known once the payload is written: a placeholder
        // first, the payload encoded straight into the file (never whole in memory), then
        // the header
        file.write_all(&[0; HEADER_LEN])?;
        let (len, crc) = {
            let mut sink = Checksummed {
                out: std::io::BufWriter::new(&mut *file),
                crc: crc32fast::Hasher::new(),
                len: 0,
                failed: None,
            };
            if let Err(e) = rmp_serde::encode::write_named(&mut sink, value) {
                // a write that failed (a full disk) is said as the I/O error it was
                if let Some(io) = sink.failed.take() {
                    return Err(io);
                }
                let message = format!("cannot encode: {e}");
                encode_error = Some(message.clone());
                return Err(std::io::Error::other(message));
            }
            sink.out.flush()?;
            (sink.len, sink.crc.finalize())
        };
        file.seek(SeekFrom::Start(0))?;
        file.write_all(&header(magic, version, len, crc))
    });
    match (written, encode_error) {
        (Ok(()), _) => Ok(()),
        (Err(_), Some(message)) => Err(FileError::Decode { path: p(), message }),
        (Err(source), None) => Err(FileError::Io { path: p(), source }),
    }
}

/// A writer that counts and checksums what passes through it, and keeps the first error of
/// the writer below (the encoder reports it as its own).
struct Checksummed<W> {
    out: W,
    crc: crc32fast::Hasher,
    len: u64,
    failed: Option<std::io::Error>,
}

impl<W: std::io::Write> std::io::Write for Checksummed<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = match self.out.write(buf) {
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => return Err(e),
            Err(e) => {
                let kind = e.kind();
                self.failed.get_or_insert(e);
                return Err(kind.into());
            }
        };
        self.crc.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// The frame's header for a payload of `len` bytes with CRC-32 `crc`.
fn header(magic: &[u8; 8], version: u32, len: u64, crc: u32) -> [u8; HEADER_LEN] {
    let mut h = [0u8; HEADER_LEN];
    h[..8].copy_from_slice(magic);
    h[8..12].copy_from_slice(&version.to_le_bytes());
    h[12..20].copy_from_slice(&len.to_le_bytes());
    h[20..24].copy_from_slice(&crc.to_le_bytes());
    h
}

/// Reads `path`, checks its frame and decodes the payload.
pub fn load<T: DeserializeOwned>(
    path: &Path,
    magic: &[u8; 8],
    version: u32,
    kind: &'static str,
) -> Result<T, FileError> {
    load_versions(path, magic, &[version], kind).map(|(_, value)| value)
}

/// [`load`] for a format that reads several versions (the newest last); also returns the
/// file's version.
pub fn load_versions<T: DeserializeOwned>(
    path: &Path,
    magic: &[u8; 8],
    versions: &[u32],
    kind: &'static str,
) -> Result<(u32, T), FileError> {
    let p = || path.display().to_string();
    let input = super::Input {
        limit: 1 << 40,
        magic,
        text: false,
        kind,
    };
    let bytes =
        super::read_input(path, input).map_err(|source| FileError::Io { path: p(), source })?;
    let (version, payload) = unframe_versions(&bytes, magic, versions, kind)
        .map_err(|source| FileError::Frame { path: p(), source })?;
    let value = rmp_serde::from_slice(payload).map_err(|e| FileError::Decode {
        path: p(),
        message: format!("cannot decode: {e}"),
    })?;
    Ok((version, value))
}

/// Frames `payload`.
pub fn frame(magic: &[u8; 8], version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&header(
        magic,
        version,
        payload.len() as u64,
        crc32fast::hash(payload),
    ));
    out.extend_from_slice(payload);
    out
}

/// Checks the frame and returns the payload.
pub fn unframe<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    version: u32,
    kind: &'static str,
) -> Result<&'a [u8], FrameError> {
    unframe_versions(bytes, magic, &[version], kind).map(|(_, payload)| payload)
}

/// [`unframe`] accepting any of `versions` (the newest last); returns the file's version too.
pub fn unframe_versions<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    versions: &[u32],
    kind: &'static str,
) -> Result<(u32, &'a [u8]), FrameError> {
    if bytes.len() < 8 || &bytes[..8] != magic {
        return Err(FrameError::Magic { kind });
    }
    if bytes.len() < HEADER_LEN {
        return Err(FrameError::Header {
            found: bytes.len() as u64,
        });
    }
    let found = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if !versions.contains(&found) {
        return Err(FrameError::Version {
            kind,
            found,
            expected: versions.last().copied().unwrap_or(0),
        });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let payload = &bytes[HEADER_LEN..];
    if payload.len() as u64 != len {
        return Err(FrameError::Length {
            expected: len,
            found: payload.len() as u64,
        });
    }
    let computed = crc32fast::hash(payload);
    if computed != crc {
        return Err(FrameError::Checksum {
            stored: crc,
            computed,
        });
    }
    Ok((found, payload))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A saved file, encoded straight into it, is byte for byte the frame of the encoded
    /// payload, and loads back.
    #[test]
    fn a_streamed_save_is_the_frame_of_its_payload() {
        let dir = std::env::temp_dir().join(format!("mstz-framed-{}", std::process::id()));
        let path = dir.join("value.bin");
        let value: Vec<(String, Vec<f64>)> = (0..2000)
            .map(|i| (format!("entry {i}"), vec![i as f64 / 7.0; 9]))
            .collect();
        save(&path, b"MSTZTEST", 5, &value).unwrap();
        let payload = rmp_serde::to_vec_named(&value).unwrap();
        assert!(payload.len() > 8192, "more than one buffer's worth");
        assert_eq!(
            std::fs::read(&path).unwrap(),
            frame(b"MSTZTEST", 5, &payload)
        );
        let back: Vec<(String, Vec<f64>)> = load(&path, b"MSTZTEST", 5, "test").unwrap();
        assert_eq!(back, value);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn round_trip_and_every_corruption_is_caught() {
        let bytes = frame(b"MSTZTEST", 3, b"hello world");
        assert_eq!(
            unframe(&bytes, b"MSTZTEST", 3, "test").unwrap(),
            b"hello world"
        );
        assert!(matches!(
            unframe(&bytes, b"MSTZTEST", 4, "test"),
            Err(FrameError::Version { found: 3, .. })
        ));
        assert!(matches!(
            unframe(&bytes[..bytes.len() - 1], b"MSTZTEST", 3, "test"),
            Err(FrameError::Length { .. })
        ));
        // A cut file says truncated, a padded one says trailing data: the cause, not a guess.
        let cut = unframe(&bytes[..bytes.len() - 1], b"MSTZTEST", 3, "test").unwrap_err();
        assert!(cut.to_string().starts_with("truncated"), "{cut}");
        let mut padded = bytes.clone();
        padded.extend_from_slice(b"xx");
        let pad = unframe(&padded, b"MSTZTEST", 3, "test").unwrap_err();
        assert!(
            pad.to_string().starts_with("2 bytes of trailing data"),
            "{pad}"
        );
        let short = unframe(&bytes[..10], b"MSTZTEST", 3, "test").unwrap_err();
        assert!(
            short
                .to_string()
                .contains("shorter than the 24-byte header"),
            "{short}"
        );
        assert!(matches!(
            unframe(&bytes, b"MSTZCACH", 3, "test"),
            Err(FrameError::Magic { .. })
        ));
        for i in HEADER_LEN..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(matches!(
                unframe(&b, b"MSTZTEST", 3, "test"),
                Err(FrameError::Checksum { .. })
            ));
        }
    }
}
