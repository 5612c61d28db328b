//! Reading recordings for `plant inspect`: one pass in file order, in bounded memory
//! (a chunk at a time, however large the file), and safe on broken files.
//!
//! A recording cut short (a killed plant, a full disk, a truncated copy) or damaged
//! still gives every message of every whole, intact chunk before the damage; the
//! reader then says what happened in an [`Ending`] instead of failing. A file that
//! does not start with the MCAP magic is a [`ReadError`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::{Metadata, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use shared::fleet::Fleet;

/// Why a file cannot be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not an MCAP recording ({why})")]
    NotMcap { path: PathBuf, why: String },
    /// MCAP, but not what our recorder writes (no run metadata, a message that does
    /// not decode): what is wrong, as printable text.
    #[error("{path}: {why}")]
    Content { path: PathBuf, why: String },
}

impl ReadError {
    /// `e`, met while using the content of the recording at `path`, as a
    /// [`ReadError::Content`]; unchanged if it is a `ReadError` already (it names its
    /// file) or an I/O error on the output (a closed pipe: `dump | head`).
    pub fn content(path: &Path, e: anyhow::Error) -> anyhow::Error {
        let passes = e
            .chain()
            .any(|c| c.is::<ReadError>() || c.is::<std::io::Error>());
        if passes {
            return e;
        }
        ReadError::Content {
            path: path.to_path_buf(),
            why: printable(&format!("{e:#}")),
        }
        .into()
    }
}

/// How a pass over a recording ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// Read to the footer and end magic.
    Complete,
    /// The data stops or goes bad before the end: everything before `at_byte` was
    /// read, the rest is lost.
    CutShort {
        at_byte: u64,
        file_bytes: u64,
        problem: String,
        /// Log time of the last message recovered (ns), if any.
        last_log_time_ns: Option<u64>,
        /// The data section was read to its end (its DataEnd record, or a record only
        /// the summary section holds, came with no message after it): every message
        /// is there, only the summary and index after the data are lost.
        data_complete: bool,
    },
}

impl Ending {
    /// The warning to print, if the file was not complete.
    pub fn warning(&self, path: &Path) -> Option<String> {
        match self {
            Ending::Complete => None,
            Ending::CutShort {
                at_byte,
                file_bytes,
                problem,
                last_log_time_ns,
                data_complete,
            } => Some(format!(
                "warning: {}: the recording is cut short or damaged at byte {at_byte} of \
                 {file_bytes} ({problem}); {}",
                path.display(),
                match (*data_complete, *last_log_time_ns) {
                    (true, _) => "it ends after its data section: every message was \
                                  recovered, only the summary and index after it are lost"
                        .to_string(),
                    (false, Some(t)) => format!(
                        "every message up to t = {:.3} s was recovered, later ones are lost",
                        t as f64 * 1e-9
                    ),
                    (false, None) => "no message could be recovered".to_string(),
                }
            )),
        }
    }

    pub fn is_complete(&self) -> bool {
        *self == Ending::Complete
    }
}

/// What a pass yields, in file order.
pub enum Item<'a> {
    Metadata(&'a Metadata),
    /// Borrowed from the reader's buffer: valid for the call it is handed to.
    Message(&'a mcap::Message<'a>),
}

/// The longest record we accept: the recorder writes chunks of 4 MiB and
/// nothing longer, so a longer one is damage.
pub const RECORD_LIMIT_BYTES: usize = 256 << 20;

/// Read buffer size: the reader asks for what it needs; this caps a single read.
const READ_BYTES: usize = 1 << 20;

/// Check the magic of `path` and open it.
pub fn open(path: &Path) -> Result<(File, u64), ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut magic = [0u8; 8];
    let mut got = 0;
    while got < magic.len() {
        match file.read(&mut magic[got..]).map_err(io)? {
            0 => break,
            n => got += n,
        }
    }
    if got < magic.len() || magic != *mcap::MAGIC {
        let why = if len == 0 {
            "the file is empty".to_string()
        } else if got < magic.len() {
            format!("only {len} bytes, no MCAP magic")
        } else {
            "it does not start with the MCAP magic bytes".to_string()
        };
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
            why,
        });
    }
    drop(file);
    let file = File::open(path).map_err(io)?;
    Ok((file, len))
}

/// `text` with control characters escaped: a damaged file's names (of topics,
/// schemas) can hold any byte, and a warning must not write them to a terminal.
pub fn printable(text: &str) -> String {
    text.chars()
        .flat_map(|c| {
            let esc: Vec<char> = if c.is_control() {
                c.escape_default().collect()
            } else {
                vec![c]
            };
            esc
        })
        .collect()
}

/// One pass over `path`: `on_item` sees every metadata record and message in file
/// order (our recorder writes them in log-time order). `on_item` returns false to stop
/// early (the ending is then `Complete`). Errors of `on_item` stop the pass and are
/// returned with the file named.
pub fn for_each(
    path: &Path,
    mut on_item: impl FnMut(Item<'_>) -> anyhow::Result<bool>,
) -> anyhow::Result<Ending> {
    for_each_unnamed(path, |item| {
        on_item(item).map_err(|e| ReadError::content(path, e))
    })
}

// One loop over the sans-io reader's events (feed it, take a record, tell where a
// broken file stops): its state (bytes fed, end of file, last log time, past the data
// section) is read and written by every arm, so it stays in one function.
#[allow(clippy::too_many_lines)]
fn for_each_unnamed(
    path: &Path,
    mut on_item: impl FnMut(Item<'_>) -> anyhow::Result<bool>,
) -> anyhow::Result<Ending> {
    let (mut file, file_bytes) = open(path)?;
    let mut reader = LinearReader::new_with_options(
        // A chunk is checked against its CRC before any of its messages is given out:
        // a damaged chunk must not pass garbage on. So a chunk the file ends inside of
        // is lost whole (`record::CHUNK_BYTES` uncompressed: seconds of sim time).
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            // A damaged length field must not make the reader buffer the world (or
            // overflow: mcap 0.26 panics on a record length near 2^64 without a limit).
            .with_record_length_limit(RECORD_LIMIT_BYTES)
            .with_emit_chunks(false),
    );
    let mut channels = mcap::read::ChannelAccumulator::<'static>::default();
    let mut fed: u64 = 0;
    let mut eof = false;
    let mut last_log_time_ns = None;
    // Past the data section: a cut from here on loses no message.
    let mut data_complete = false;
    let cut =
        |fed: u64, problem: String, last: Option<u64>, data_complete: bool| Ending::CutShort {
            at_byte: fed.min(file_bytes),
            file_bytes,
            problem: printable(&problem),
            last_log_time_ns: last,
            data_complete,
        };
    loop {
        let Some(event) = reader.next_event() else {
            return Ok(Ending::Complete);
        };
        let event = match event {
            Ok(e) => e,
            Err(e) => {
                let problem = if eof {
                    "the file ends in the middle of a record".to_string()
                } else {
                    e.to_string()
                };
                return Ok(cut(fed, problem, last_log_time_ns, data_complete));
            }
        };
        match event {
            LinearReadEvent::ReadRequest(want) => {
                if eof {
                    return Ok(cut(
                        fed,
                        "the file ends in the middle of a record".into(),
                        last_log_time_ns,
                        data_complete,
                    ));
                }
                let buf = reader.insert(want.clamp(1, READ_BYTES));
                let n = loop {
                    match file.read(buf) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => {
                            return Err(ReadError::Io {
                                path: path.to_path_buf(),
                                source: e,
                            }
                            .into());
                        }
                    }
                };
                eof = n == 0;
                fed += n as u64;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { data, opcode } => {
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        return Ok(cut(fed, e.to_string(), last_log_time_ns, data_complete));
                    }
                };
                let linked = match record {
                    Record::Schema { header, data } => {
                        channels.add_schema_from_slice(header, &data).map(|_| None)
                    }
                    Record::Channel(c) => channels.add_channel(c).map(|_| None),
                    Record::Message { header, data } => match channels.get(header.channel_id) {
                        Some(channel) => Ok(Some(Ok(mcap::Message {
                            channel,
                            sequence: header.sequence,
                            log_time: header.log_time,
                            publish_time: header.publish_time,
                            // No copy: the message is only lent to `on_item`.
                            data,
                        }))),
                        None => Err(mcap::McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        )),
                    },
                    Record::Metadata(m) => Ok(Some(Err(m))),
                    // Records of the end of the data section and of the summary section.
                    Record::DataEnd(_)
                    | Record::Statistics(_)
                    | Record::ChunkIndex(_)
                    | Record::MetadataIndex(_)
                    | Record::AttachmentIndex(_)
                    | Record::SummaryOffset(_)
                    | Record::Footer(_) => {
                        data_complete = true;
                        Ok(None)
                    }
                    _ => Ok(None),
                };
                let keep_going = match linked {
                    Err(e) => {
                        return Ok(cut(fed, e.to_string(), last_log_time_ns, data_complete));
                    }
                    Ok(None) => true,
                    Ok(Some(Ok(msg))) => {
                        let go = on_item(Item::Message(&msg))?;
                        last_log_time_ns = Some(msg.log_time);
                        // A message after it: that end was damage, not the end.
                        data_complete = false;
                        go
                    }
                    Ok(Some(Err(meta))) => on_item(Item::Metadata(&meta))?,
                };
                if !keep_going {
                    return Ok(Ending::Complete);
                }
            }
        }
    }
}

/// The run metadata (`writer::RUN_METADATA`) of the recording at `path`: read from
/// the start of the file, where the recorder writes it, so a file cut short has it.
pub fn run_metadata(path: &Path) -> anyhow::Result<BTreeMap<String, String>> {
    let mut found = None;
    let ending = for_each(path, |item| {
        if let Item::Metadata(m) = item
            && m.name == crate::recording::writer::RUN_METADATA
        {
            found = Some(m.metadata.clone());
            return Ok(false);
        }
        Ok(true)
    })?;
    found.ok_or_else(|| {
        ReadError::Content {
            path: path.to_path_buf(),
            why: format!(
                "the recording has no `{}` metadata{}",
                crate::recording::writer::RUN_METADATA,
                if ending.is_complete() {
                    ""
                } else {
                    " (it is cut short before it)"
                }
            ),
        }
        .into()
    })
}

/// The fleet a recording was made with (its run metadata).
pub fn run_fleet(path: &Path) -> anyhow::Result<Fleet> {
    let meta = run_metadata(path)?;
    let content = |why: String| ReadError::Content {
        path: path.to_path_buf(),
        why,
    };
    let toml = meta
        .get("fleet_toml")
        .ok_or_else(|| content("the run metadata lacks `fleet_toml`".into()))?;
    Ok(Fleet::from_toml_str(toml, "<recording metadata>")
        .map_err(|e| content(format!("the fleet in its run metadata: {e}")))?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_that_is_not_mcap_is_refused_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty.mcap");
        std::fs::write(&empty, b"").unwrap();
        let e = open(&empty).unwrap_err().to_string();
        assert!(
            e.contains("not an MCAP recording (the file is empty)"),
            "{e}"
        );
        let toml = dir.path().join("fleet.toml");
        std::fs::write(&toml, b"[road]\nlanes = [\"a\"]\n").unwrap();
        let e = open(&toml).unwrap_err().to_string();
        assert!(e.contains("does not start with the MCAP magic"), "{e}");
        let short = dir.path().join("short.mcap");
        std::fs::write(&short, &mcap::MAGIC[..4]).unwrap();
        assert!(
            open(&short)
                .unwrap_err()
                .to_string()
                .contains("only 4 bytes")
        );
        let missing = dir.path().join("missing.mcap");
        assert!(matches!(open(&missing), Err(ReadError::Io { .. })));
    }

    #[test]
    fn a_cut_after_the_data_section_says_no_message_was_lost() {
        let src = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/corpus/mcap/coop_lossy.mcap");
        let bytes = std::fs::read(&src).unwrap();
        // The footer's summary start: the DataEnd record (13 bytes) is right before it.
        let footer = bytes.len() - 37;
        let summary_start =
            u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize;
        let dir = tempfile::tempdir().unwrap();
        let cut = dir.path().join("cut.mcap");
        let warning_at = |at: usize| {
            std::fs::write(&cut, &bytes[..at]).unwrap();
            let mut n = 0u64;
            let ending = for_each(&cut, |item| {
                n += u64::from(matches!(item, Item::Message(_)));
                Ok(true)
            })
            .unwrap();
            (n, ending.warning(&cut).unwrap())
        };
        let (all, _) = warning_at(bytes.len() - 1);
        for at in [summary_start, summary_start + 100, bytes.len() - 1] {
            let (n, w) = warning_at(at);
            assert_eq!(n, all, "cut at {at}");
            assert!(w.contains("cut short or damaged"), "{w}");
            assert!(
                w.contains("every message was recovered"),
                "cut at {at}: {w}"
            );
        }
        // Before its DataEnd the reader cannot tell whether more chunks were to come.
        let (_, w) = warning_at(summary_start - 13);
        assert!(w.contains("later ones are lost"), "{w}");
    }
}
