//! Opening a dataset file as buffered text whatever its compression, and reading it line by line
//! with 1-based line numbers and errors that name the file and line.
//!
//! The compression is detected from the first bytes, never from the file name: `1f 8b` is gzip
//! (read with `flate2`, concatenated members included), `BZh` is bzip2 (read with `bzip2`'s
//! pure-Rust decoder, concatenated streams included), anything else is plain text.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use crate::error::DatasetError;

/// How a file is compressed, detected from its magic bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// Not compressed.
    Plain,
    /// gzip (`1f 8b`).
    Gzip,
    /// bzip2 (`BZh`).
    Bzip2,
}

impl Compression {
    /// The compression whose magic bytes start `head` (plain when none matches).
    pub fn detect(head: &[u8]) -> Self {
        if head.starts_with(&[0x1f, 0x8b]) {
            Compression::Gzip
        } else if head.starts_with(b"BZh") {
            Compression::Bzip2
        } else {
            Compression::Plain
        }
    }
}

/// A buffered, decompressed text source.
pub type TextSource = Box<dyn BufRead + Send>;

/// Wraps `reader` in the decoder its first bytes call for.
pub fn decompress<R: Read + Send + 'static>(
    reader: R,
    file: &str,
) -> Result<(TextSource, Compression), DatasetError> {
    let mut buffered = BufReader::with_capacity(1 << 16, reader);
    let head = buffered
        .fill_buf()
        .map_err(|e| DatasetError::Io { file: file.to_owned(), message: e.to_string() })?;
    let compression = Compression::detect(head);
    let source: TextSource = match compression {
        Compression::Plain => Box::new(buffered),
        Compression::Gzip => Box::new(BufReader::with_capacity(
            1 << 16,
            flate2::bufread::MultiGzDecoder::new(buffered),
        )),
        Compression::Bzip2 => Box::new(BufReader::with_capacity(
            1 << 16,
            bzip2::bufread::MultiBzDecoder::new(buffered),
        )),
    };
    Ok((source, compression))
}

/// Opens `path` as decompressed buffered text.
pub fn open_text(path: &Path) -> Result<(TextSource, Compression), DatasetError> {
    let file = File::open(path).map_err(|e| DatasetError::io(path, &e))?;
    decompress(file, &path.display().to_string())
}

/// Reads the whole of `path` (plain, gzip or bzip2) as UTF-8 text.
pub fn read_text(path: &Path) -> Result<String, DatasetError> {
    let (mut source, _) = open_text(path)?;
    let mut text = String::new();
    source.read_to_string(&mut text).map_err(|e| DatasetError::io(path, &e))?;
    Ok(text)
}

/// Reads lines one at a time, reusing one buffer, counting 1-based line numbers.
pub(crate) struct Lines<R> {
    reader: R,
    file: String,
    line_no: usize,
    bytes: Vec<u8>,
    text: String,
    failed: bool,
}

impl<R: BufRead> Lines<R> {
    pub(crate) fn new(reader: R, file: String) -> Self {
        Self { reader, file, line_no: 0, bytes: Vec::new(), text: String::new(), failed: false }
    }

    pub(crate) fn file(&self) -> &str {
        &self.file
    }

    /// The next line (without its end of line), its number and the file name; `None` at the
    /// end or after an I/O error (which is returned once).
    pub(crate) fn next_line(&mut self) -> Option<Result<(usize, &str, &str), DatasetError>> {
        if self.failed {
            return None;
        }
        self.bytes.clear();
        match self.reader.read_until(b'\n', &mut self.bytes) {
            Ok(0) => None,
            Ok(_) => {
                self.line_no += 1;
                while matches!(self.bytes.last(), Some(b'\n' | b'\r')) {
                    self.bytes.pop();
                }
                self.text.clear();
                match std::str::from_utf8(&self.bytes) {
                    Ok(s) => self.text.push_str(s),
                    Err(e) => {
                        return Some(Err(crate::error::malformed(
                            &self.file,
                            self.line_no,
                            format!("not UTF-8 text ({e})"),
                            &String::from_utf8_lossy(&self.bytes),
                        )));
                    }
                }
                let text = if self.line_no == 1 {
                    self.text.strip_prefix('\u{feff}').unwrap_or(&self.text)
                } else {
                    &self.text
                };
                Some(Ok((self.line_no, text, &self.file)))
            }
            Err(e) => {
                self.failed = true;
                Some(Err(DatasetError::Io {
                    file: self.file.clone(),
                    message: format!("after line {}: {e}", self.line_no),
                }))
            }
        }
    }
}
