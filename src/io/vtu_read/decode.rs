//! The data of one `DataArray`: inline ASCII, or base64 appended data with a UInt64 byte
//! count, zlib-compressed in VTK's block layout or not, as little-endian values.

use std::io::Read as _;

use base64::Engine as _;
use thiserror::Error;

/// The values of one array.
#[derive(Debug, Clone, PartialEq)]
pub enum VtuValues {
    Float64(Vec<f64>),
    Int64(Vec<i64>),
    Int32(Vec<i32>),
    UInt8(Vec<u8>),
}

impl VtuValues {
    pub fn len(&self) -> usize {
        match self {
            Self::Float64(v) => v.len(),
            Self::Int64(v) => v.len(),
            Self::Int32(v) => v.len(),
            Self::UInt8(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every value as `f64` (exact for the integer types mstz writes).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Self::Float64(v) => v.clone(),
            Self::Int64(v) => v.iter().map(|&x| x as f64).collect(),
            Self::Int32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::UInt8(v) => v.iter().map(|&x| f64::from(x)).collect(),
        }
    }
}

/// What is wrong with one array's data.
#[derive(Debug, Error)]
pub(super) enum DecodeError {
    #[error("'{0}' is not a number")]
    NotANumber(String),
    #[error("type '{0}' is not read")]
    Type(String),
    #[error("{bytes} bytes are not whole {size}-byte values")]
    Ragged { bytes: usize, size: usize },
    #[error("the appended data ends before {0} bytes from offset {1}")]
    Truncated(usize, usize),
    #[error("bad base64 at offset {at}: {message}")]
    Base64 { at: usize, message: String },
    #[error("a header gives {0} compressed blocks, more than the file holds")]
    Blocks(u64),
    #[error("compressed block {block}: {message}")]
    Inflate { block: usize, message: String },
}

pub(super) fn parse_ascii(kind: &str, text: &str) -> Result<VtuValues, DecodeError> {
    fn all<T: std::str::FromStr>(text: &str) -> Result<Vec<T>, DecodeError> {
        text.split_whitespace()
            .map(|w| {
                w.parse::<T>()
                    .map_err(|_| DecodeError::NotANumber(w.into()))
            })
            .collect()
    }
    Ok(match kind {
        "Float64" => VtuValues::Float64(all(text)?),
        "Int64" => VtuValues::Int64(all(text)?),
        "Int32" => VtuValues::Int32(all(text)?),
        "UInt8" => VtuValues::UInt8(all(text)?),
        other => return Err(DecodeError::Type(other.into())),
    })
}

pub(super) fn from_bytes(kind: &str, bytes: &[u8]) -> Result<VtuValues, DecodeError> {
    fn words<const N: usize, T>(bytes: &[u8], f: fn([u8; N]) -> T) -> Result<Vec<T>, DecodeError> {
        let (chunks, rest) = bytes.as_chunks::<N>();
        if !rest.is_empty() {
            return Err(DecodeError::Ragged {
                bytes: bytes.len(),
                size: N,
            });
        }
        Ok(chunks.iter().map(|c| f(*c)).collect())
    }
    Ok(match kind {
        "Float64" => VtuValues::Float64(words(bytes, f64::from_le_bytes)?),
        "Int64" => VtuValues::Int64(words(bytes, i64::from_le_bytes)?),
        "Int32" => VtuValues::Int32(words(bytes, i32::from_le_bytes)?),
        "UInt8" => VtuValues::UInt8(bytes.to_vec()),
        other => return Err(DecodeError::Type(other.into())),
    })
}

/// The base64 text of `bytes` bytes (a count read from the file, so any size) starting at
/// character `at` of `block`, decoded.
fn decode_at(block: &str, at: usize, bytes: u64) -> Result<Vec<u8>, DecodeError> {
    let truncated = || DecodeError::Truncated(bytes as usize, at);
    let chars = bytes
        .div_ceil(3)
        .checked_mul(4)
        .and_then(|c| usize::try_from(c).ok())
        .ok_or_else(truncated)?;
    let text = at
        .checked_add(chars)
        .and_then(|end| block.get(at..end))
        .ok_or_else(truncated)?;
    let mut out = base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(|e| DecodeError::Base64 {
            at,
            message: e.to_string(),
        })?;
    let bytes = bytes as usize; // fits: `chars` did
    if out.len() < bytes {
        return Err(truncated());
    }
    out.truncate(bytes);
    Ok(out)
}

fn u64_at(bytes: &[u8], k: usize) -> u64 {
    u64::from_le_bytes(bytes[8 * k..8 * k + 8].try_into().expect("8 bytes"))
}

/// An uncompressed appended array: one UInt64 byte count and the data, encoded together.
pub(super) fn decode_raw(block: &str, offset: usize) -> Result<Vec<u8>, DecodeError> {
    let head = decode_at(block, offset, 8)?;
    let n = u64_at(&head, 0).saturating_add(8);
    let mut all = decode_at(block, offset, n)?;
    Ok(all.split_off(8))
}

/// VTK's compressed layout: a header [blocks, block size, last block's size, each block's
/// compressed size] encoded on its own, then the compressed blocks encoded together.
pub(super) fn decode_compressed(block: &str, offset: usize) -> Result<Vec<u8>, DecodeError> {
    let first = decode_at(block, offset, 24)?;
    let blocks = u64_at(&first, 0);
    if blocks > block.len() as u64 {
        return Err(DecodeError::Blocks(blocks));
    }
    let blocks = blocks as usize;
    let header_bytes = 8 * (3 + blocks);
    let header = decode_at(block, offset, header_bytes as u64)?;
    let sizes: Vec<u64> = (0..blocks).map(|k| u64_at(&header, 3 + k)).collect();
    let total = sizes.iter().fold(0u64, |a, &s| a.saturating_add(s));
    let data_at = offset + header_bytes.div_ceil(3) * 4;
    let data = decode_at(block, data_at, total)?;
    let mut out = Vec::new();
    let mut start = 0;
    for (k, &size) in sizes.iter().enumerate() {
        let size = size as usize; // their sum fits: `data` holds them
        let mut z = flate2::read::ZlibDecoder::new(&data[start..start + size]);
        z.read_to_end(&mut out).map_err(|e| DecodeError::Inflate {
            block: k,
            message: e.to_string(),
        })?;
        start += size;
    }
    Ok(out)
}
