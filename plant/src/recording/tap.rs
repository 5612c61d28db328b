//! A second reader of what the writer writes, while it writes it: `plant run --live`
//! serves it (`crate::live`). The tap is given each channel once, before the first
//! message, and then every message in the order and with the log time the file gets
//! it. It runs on the writer thread, never on the lockstep loop, and must not block:
//! what it cannot pass on at once it drops and counts.

/// One channel of the recording as a tap sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct TapChannel {
    /// The recording's channel id; the messages name it.
    pub id: u16,
    pub topic: String,
    /// Always `json`.
    pub message_encoding: String,
    pub schema_name: String,
    /// Always `jsonschema`.
    pub schema_encoding: String,
    /// The JSON schema, as in the file.
    pub schema: String,
}

pub trait Tap: Send {
    /// Every channel of the recording, once, before any message.
    fn advertise(&mut self, channels: Vec<TapChannel>);
    /// One message as written to the file.
    fn message(&mut self, channel: u16, log_time_ns: u64, data: &[u8]);
}

/// The channels and schemas the writer adds, kept for the tap (only when there is
/// one: without a tap the catalog stays empty).
#[derive(Debug, Default)]
pub(crate) struct Catalog {
    keep: bool,
    schemas: Vec<(u16, String, String)>,
    channels: Vec<TapChannel>,
}

impl Catalog {
    pub(crate) fn new(keep: bool) -> Self {
        Self {
            keep,
            ..Self::default()
        }
    }

    pub(crate) fn schema<W: std::io::Write + std::io::Seek>(
        &mut self,
        w: &mut mcap::Writer<W>,
        name: &str,
        data: &[u8],
    ) -> Result<u16, mcap::McapError> {
        let id = w.add_schema(name, "jsonschema", data)?;
        if self.keep {
            let text = String::from_utf8_lossy(data).into_owned();
            self.schemas.push((id, name.to_string(), text));
        }
        Ok(id)
    }

    pub(crate) fn channel<W: std::io::Write + std::io::Seek>(
        &mut self,
        w: &mut mcap::Writer<W>,
        topic: &str,
        schema: u16,
    ) -> Result<u16, mcap::McapError> {
        let id = w.add_channel(schema, topic, "json", &std::collections::BTreeMap::new())?;
        if self.keep {
            let (name, text) = self
                .schemas
                .iter()
                .find(|(s, _, _)| *s == schema)
                .map(|(_, n, t)| (n.clone(), t.clone()))
                .unwrap_or_default();
            self.channels.push(TapChannel {
                id,
                topic: topic.to_string(),
                message_encoding: "json".into(),
                schema_name: name,
                schema_encoding: "jsonschema".into(),
                schema: text,
            });
        }
        Ok(id)
    }

    pub(crate) fn into_channels(self) -> Vec<TapChannel> {
        self.channels
    }
}
