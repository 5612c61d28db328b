//! The part of the Foxglove WebSocket protocol (`foxglove.websocket.v1`, the
//! published spec of github.com/foxglove/ws-protocol, `docs/spec.md`) a recording's
//! live view needs: the server says who it is and advertises its channels; a client
//! subscribes and unsubscribes; the server sends each subscribed message as a binary
//! frame. Pure: text in, text or bytes out.

use serde::{Deserialize, Serialize};

use crate::recording::tap::TapChannel;

/// The subprotocol a client must offer.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Binary opcode of a message data frame.
const MESSAGE_DATA: u8 = 0x01;

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct ServerInfo<'a> {
    op: &'static str,
    name: &'a str,
    capabilities: [&'static str; 0],
    metadata: std::collections::BTreeMap<&'static str, &'a str>,
    session_id: &'a str,
}

/// `serverInfo`, the first message to every client.
pub fn server_info(name: &str, session_id: &str, run: &str) -> String {
    let mut metadata = std::collections::BTreeMap::new();
    metadata.insert("run", run);
    serde_json::to_string(&ServerInfo {
        op: "serverInfo",
        name,
        capabilities: [],
        metadata,
        session_id,
    })
    .expect("serverInfo serialises")
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct Advertised<'a> {
    id: u32,
    topic: &'a str,
    encoding: &'a str,
    schema_name: &'a str,
    schema: &'a str,
    schema_encoding: &'a str,
}

#[derive(Serialize)]
struct Advertise<'a> {
    op: &'static str,
    channels: Vec<Advertised<'a>>,
}

/// `advertise` of every channel, by the recording's channel ids.
pub fn advertise(channels: &[TapChannel]) -> String {
    let channels = channels
        .iter()
        .map(|c| Advertised {
            id: u32::from(c.id),
            topic: &c.topic,
            encoding: &c.message_encoding,
            schema_name: &c.schema_name,
            schema: &c.schema,
            schema_encoding: &c.schema_encoding,
        })
        .collect();
    serde_json::to_string(&Advertise {
        op: "advertise",
        channels,
    })
    .expect("advertise serialises")
}

/// `status` (0 info, 1 warning, 2 error).
pub fn status(level: u8, message: &str) -> String {
    serde_json::json!({"op": "status", "level": level, "message": message}).to_string()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    pub id: u32,
    pub channel_id: u32,
}

/// What a client asks, as far as this server answers it.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ClientOp {
    Subscribe {
        subscriptions: Vec<Subscription>,
    },
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        subscription_ids: Vec<u32>,
    },
}

/// A client's text message: Ok(None) for an operation this server does not offer
/// (it advertises no capability that would make one valid), Err for text that is
/// not the protocol.
pub fn parse_client(text: &str) -> Result<Option<ClientOp>, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    match v.get("op").and_then(|op| op.as_str()) {
        Some("subscribe" | "unsubscribe") => serde_json::from_value(v)
            .map(Some)
            .map_err(|e| format!("bad {}: {e}", text.chars().take(80).collect::<String>())),
        Some(_) => Ok(None),
        None => Err("a message without \"op\"".into()),
    }
}

/// A message data frame: opcode, subscription id (u32 LE), log time in ns (u64 LE),
/// the message as recorded.
pub fn message_data(subscription: u32, log_time_ns: u64, data: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + data.len());
    frame.push(MESSAGE_DATA);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&log_time_ns.to_le_bytes());
    frame.extend_from_slice(data);
    frame
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_and_messages_are_as_the_spec_writes_them() {
        let f = message_data(7, 0x0102_0304_0506_0708, b"{}");
        assert_eq!(
            f,
            [1, 7, 0, 0, 0, 8, 7, 6, 5, 4, 3, 2, 1, b'{', b'}'].to_vec()
        );
        let info: serde_json::Value =
            serde_json::from_str(&server_info("plant", "s1", "p1")).unwrap();
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(info["capabilities"], serde_json::json!([]));
        assert_eq!(info["sessionId"], "s1");
        let adv: serde_json::Value = serde_json::from_str(&advertise(&[TapChannel {
            id: 3,
            topic: "/scene/cars".into(),
            message_encoding: "json".into(),
            schema_name: "foxglove.SceneUpdate".into(),
            schema_encoding: "jsonschema".into(),
            schema: "{}".into(),
        }]))
        .unwrap();
        assert_eq!(adv["channels"][0]["schemaName"], "foxglove.SceneUpdate");
        assert_eq!(adv["channels"][0]["schemaEncoding"], "jsonschema");
        assert_eq!(adv["channels"][0]["id"], 3);

        assert_eq!(
            parse_client(r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3}]}"#),
            Ok(Some(ClientOp::Subscribe {
                subscriptions: vec![Subscription {
                    id: 0,
                    channel_id: 3
                }]
            }))
        );
        assert_eq!(
            parse_client(r#"{"op":"unsubscribe","subscriptionIds":[0]}"#),
            Ok(Some(ClientOp::Unsubscribe {
                subscription_ids: vec![0]
            }))
        );
        assert_eq!(
            parse_client(r#"{"op":"getParameters","parameterNames":[]}"#),
            Ok(None)
        );
        assert!(parse_client("[1]").is_err());
        assert!(parse_client(r#"{"op":"subscribe"}"#).is_err());
    }
}
