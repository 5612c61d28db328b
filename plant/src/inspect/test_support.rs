//! Recordings made in memory for the inspect tools' unit tests.

use std::collections::BTreeMap;
use std::io::Cursor;

use crate::recording::writer::{RUN_METADATA, topic};
use shared::fleet::Fleet;
use shared::msg::{Command, Mode, Sensed};

/// A two-car recording: car 1 ends its trip at tick 3, car 2 runs to tick 4 and its
/// command for tick 2 is missing.
pub fn tiny_recording() -> (Vec<u8>, Fleet) {
    let mut fleet = Fleet::paper();
    fleet.cars.truncate(2);
    let fleet_toml = toml::to_string(&fleet).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut meta = BTreeMap::new();
    meta.insert("fleet_toml".to_string(), fleet_toml);
    meta.insert("policy".to_string(), "ego".to_string());
    meta.insert("seed".to_string(), "0".to_string());
    meta.insert("step_s".to_string(), "0.01".to_string());
    w.write_metadata(&mcap::records::Metadata {
        name: RUN_METADATA.to_string(),
        metadata: meta,
    })
    .unwrap();
    let schema = w.add_schema("v2x.Any", "jsonschema", b"{}").unwrap();
    let mut ch = BTreeMap::new();
    for id in [1u32, 2] {
        for t in [topic::sensed(id), topic::cmd(id)] {
            ch.insert(
                t.clone(),
                w.add_channel(schema, &t, "json", &BTreeMap::new()).unwrap(),
            );
        }
    }
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, topic: String, k: u64, data: Vec<u8>| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch[&topic],
                sequence: seq,
                log_time: k * 10_000_000,
                publish_time: k * 10_000_000,
            },
            &data,
        )
        .unwrap();
    };
    for k in 0..5u64 {
        for (id, lane) in [(1u32, 0u8), (2, 1)] {
            let s = Sensed {
                k,
                t_s: k as f64 * 0.01,
                id,
                lane,
                finished: u8::from(id == 1 && k >= 3),
                x_front_m: -300.0 + k as f64 * 0.1,
                speed_mps: 10.0 + 0.1 * k as f64,
                accel_mps2: 0.5 * id as f64,
                ..Sensed::default()
            };
            put(
                &mut w,
                topic::sensed(id),
                k,
                serde_json::to_vec(&s).unwrap(),
            );
        }
        for id in [1u32, 2] {
            if id == 2 && k == 2 {
                continue;
            }
            let c = Command {
                k,
                id,
                mode: (if k == 0 {
                    Mode::Waiting
                } else {
                    Mode::EcoApproach
                }) as u8,
                planned_arrival_s: f64::NAN,
                ..Command::default()
            };
            put(&mut w, topic::cmd(id), k, serde_json::to_vec(&c).unwrap());
        }
    }
    w.finish().unwrap();
    (w.into_inner().into_inner(), fleet)
}
