//! The stream file format: one JSON document holding a whole [`Stream`],
//! ground truth included.
//!
//! ```text
//! {"format": "diptych-stream", "version": 1, "stream": { ...Stream... }}
//! ```
//!
//! The `stream` member is the serde form of [`Stream`] (nalgebra matrices
//! as flat column-major arrays; the text is compact, one line). Readers check the tag and version before
//! the body; writers refuse a stream that [`Stream::validate`] rejects (JSON
//! has no NaN) and write whole-or-nothing: to a temporary file in the target
//! directory, renamed over the target once complete.

use crate::error::{DatasetError, ParseError};
use diptych_core::stream::Stream;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The `format` tag of a stream file.
pub const STREAM_FORMAT: &str = "diptych-stream";
/// The version this crate writes and reads.
pub const STREAM_VERSION: u32 = 1;

#[derive(Serialize)]
struct EnvelopeOut<'a> {
    format: &'a str,
    version: u32,
    stream: &'a Stream,
}

#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<u32>,
}

#[derive(Deserialize)]
struct EnvelopeIn {
    stream: Stream,
}

/// The JSON text of a stream file.
pub fn stream_to_json(stream: &Stream) -> Result<String, DatasetError> {
    stream.validate()?;
    let envelope = EnvelopeOut {
        format: STREAM_FORMAT,
        version: STREAM_VERSION,
        stream,
    };
    serde_json::to_string(&envelope).map_err(|e| DatasetError::Invalid {
        file: PathBuf::from(&stream.name),
        message: e.to_string(),
    })
}

/// Writes a stream file whole-or-nothing (temporary file, then rename).
pub fn write_stream(path: &Path, stream: &Stream) -> Result<(), DatasetError> {
    let json = stream_to_json(stream)?;
    let io = |source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    };
    let name = path.file_name().ok_or_else(|| {
        DatasetError::Unrecognised(format!("{}: not a file name", path.display()))
    })?;
    let mut temp_name = std::ffi::OsString::from(".");
    temp_name.push(name);
    temp_name.push(format!(".{}.tmp", std::process::id()));
    let temp = path.with_file_name(temp_name);
    let written = std::fs::File::create(&temp).and_then(|mut f| {
        f.write_all(json.as_bytes())?;
        f.sync_all()
    });
    if let Err(e) = written.and_then(|()| std::fs::rename(&temp, path)) {
        // Best effort: the temporary file may not exist.
        let _ = std::fs::remove_file(&temp);
        return Err(io(e));
    }
    Ok(())
}

/// Parses the text of a stream file; errors name `file`.
pub fn stream_from_json(text: &str, file: &Path) -> Result<Stream, DatasetError> {
    let parse_error = |e: serde_json::Error, expected: &str| ParseError {
        file: file.to_path_buf(),
        line: e.line().max(1),
        column: e.column().max(1),
        expected: expected.to_string(),
        found: e.to_string(),
    };
    let header: Header = serde_json::from_str(text)
        .map_err(|e| parse_error(e, "a JSON object with `format` and `version`"))?;
    match (header.format.as_deref(), header.version) {
        (Some(STREAM_FORMAT), Some(STREAM_VERSION)) => {}
        (Some(STREAM_FORMAT), version) => {
            return Err(DatasetError::Unrecognised(format!(
                "{}: {STREAM_FORMAT} version {version:?}, this reader knows version {STREAM_VERSION}",
                file.display()
            )));
        }
        (format, _) => {
            return Err(DatasetError::Unrecognised(format!(
                "{}: format {format:?} is not \"{STREAM_FORMAT}\"",
                file.display()
            )));
        }
    }
    let envelope: EnvelopeIn = serde_json::from_str(text)
        .map_err(|e| parse_error(e, "a diptych-stream version 1 body"))?;
    envelope
        .stream
        .validate()
        .map_err(|e| DatasetError::Invalid {
            file: file.to_path_buf(),
            message: e.message,
        })?;
    Ok(envelope.stream)
}

/// Reads a stream file.
pub fn read_stream(path: &Path) -> Result<Stream, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    stream_from_json(&text, path)
}
