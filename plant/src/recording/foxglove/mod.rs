//! The part of Foxglove's well-known schemas the scene topics use, in their JSON
//! encoding: `foxglove.SceneUpdate` and `foxglove.FrameTransforms`, field for field as
//! the official JSON schemas (`SceneUpdate.json`, `FrameTransforms.json` beside this
//! file, from the npm package `@foxglove/schemas` 2.1.0, MIT licence: see `NOTICE`)
//! declare them. Every field is required there, so every field is written here, empty
//! arrays included.
//!
//! Written by hand rather than taken from the `foxglove` crate: its schema types are
//! protobuf messages (prost), and the recording is JSON throughout so that every tool
//! that reads one of its topics reads them all. `tests/interop/check_scene.py` checks
//! every scene message of a recording against the published schemas and that the
//! schemas embedded here are those.

use serde::de::{Deserializer, IgnoredAny};
use serde::ser::{SerializeSeq, Serializer};
use serde::{Deserialize, Serialize};

/// The official JSON schema of `foxglove.SceneUpdate` (compact, as published).
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("SceneUpdate.json");
/// The official JSON schema of `foxglove.FrameTransforms` (compact, as published).
pub const FRAME_TRANSFORMS_SCHEMA: &str = include_str!("FrameTransforms.json");

/// Schema names as Foxglove recognises them.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
pub const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";

/// A timestamp (`time`): whole seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A duration; zero is "until replaced or deleted" for an entity's lifetime.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nsec: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl Pose {
    /// At `(x, y, z)`, axes those of its frame.
    pub fn at(x: f64, y: f64, z: f64) -> Self {
        Self {
            position: Vector3 { x, y, z },
            orientation: Quaternion::IDENTITY,
        }
    }
}

/// RGBA, each in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

impl Color {
    pub const fn rgb(r: f64, g: f64, b: f64) -> Self {
        Self { r, g, b, a: 1.0 }
    }
}

pub type Point3 = Vector3;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CubePrimitive {
    /// The cube's centre and orientation.
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

/// `foxglove.LineType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "u8")]
pub enum LineType {
    Strip = 0,
    Loop = 1,
    List = 2,
}

impl TryFrom<u8> for LineType {
    type Error = String;
    fn try_from(n: u8) -> Result<Self, String> {
        [Self::Strip, Self::Loop, Self::List]
            .into_iter()
            .find(|t| *t as u8 == n)
            .ok_or_else(|| format!("{n} is not a foxglove.LineType"))
    }
}

impl Serialize for LineType {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(*self as u8)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinePrimitive {
    #[serde(rename = "type")]
    pub kind: LineType,
    pub pose: Pose,
    /// Width, m (or pixels when `scale_invariant`).
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Point3>,
    pub color: Color,
    /// Per-point colours; empty: `color` for every point.
    pub colors: Vec<Color>,
    /// Indices into `points`; empty: all in order.
    pub indices: Vec<u32>,
}

impl LinePrimitive {
    /// A line of one colour through `points`, `thickness` m wide.
    pub fn new(kind: LineType, points: Vec<Point3>, thickness: f64, color: Color) -> Self {
        Self {
            kind,
            pose: Pose::at(0.0, 0.0, 0.0),
            thickness,
            scale_invariant: false,
            points,
            color,
            colors: Vec::new(),
            indices: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TextPrimitive {
    pub pose: Pose,
    /// Faces the camera whatever its angle.
    pub billboard: bool,
    pub font_size: f64,
    /// `font_size` in pixels rather than metres.
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// An array the schema requires that the scene never fills (arrows, spheres,
/// cylinders, triangles, models): written as `[]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Unused;

impl Serialize for Unused {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_seq(Some(0))?.end()
    }
}

/// Read back as written: an empty array (anything else is not a scene of ours).
impl<'de> Deserialize<'de> for Unused {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let items = Vec::<IgnoredAny>::deserialize(d)?;
        if items.is_empty() {
            Ok(Unused)
        } else {
            Err(serde::de::Error::invalid_length(
                items.len(),
                &"an empty array",
            ))
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    /// Unique on its topic; an entity with the id of an earlier one replaces it.
    pub id: String,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Unused,
    pub cubes: Vec<CubePrimitive>,
    pub spheres: Unused,
    pub cylinders: Unused,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Unused,
    pub texts: Vec<TextPrimitive>,
    pub models: Unused,
}

impl SceneEntity {
    /// An empty entity `id` in `frame_id` at `timestamp`, shown until replaced.
    pub fn new(timestamp: Time, frame_id: &str, id: String) -> Self {
        Self {
            timestamp,
            frame_id: frame_id.to_string(),
            id,
            lifetime: Duration::default(),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Unused,
            cubes: Vec::new(),
            spheres: Unused,
            cylinders: Unused,
            lines: Vec::new(),
            triangles: Unused,
            texts: Vec::new(),
            models: Unused,
        }
    }
}

/// `foxglove.SceneEntityDeletionType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "u8")]
pub enum DeletionType {
    MatchingId = 0,
    All = 1,
}

impl TryFrom<u8> for DeletionType {
    type Error = String;
    fn try_from(n: u8) -> Result<Self, String> {
        [Self::MatchingId, Self::All]
            .into_iter()
            .find(|t| *t as u8 == n)
            .ok_or_else(|| format!("{n} is not a foxglove.SceneEntityDeletionType"))
    }
}

impl Serialize for DeletionType {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(*self as u8)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntityDeletion {
    /// Entities older than this go.
    pub timestamp: Time,
    #[serde(rename = "type")]
    pub kind: DeletionType,
    /// Matched when `kind` is `MatchingId`.
    pub id: String,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SceneUpdate {
    /// Applied before `entities`.
    pub deletions: Vec<SceneEntityDeletion>,
    pub entities: Vec<SceneEntity>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every property the official schema lists for a type, in the schema.
    fn required(schema: &serde_json::Value) -> Vec<String> {
        let mut r: Vec<String> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect();
        r.sort();
        r
    }

    fn keys(v: &serde_json::Value) -> Vec<String> {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    }

    /// The messages carry exactly the fields the published schemas require (the
    /// whole check against the schemas, with a JSON Schema validator, is
    /// `tests/interop/check_scene.py`).
    #[test]
    fn messages_have_the_fields_the_published_schemas_require() {
        let scene: serde_json::Value = serde_json::from_str(SCENE_UPDATE_SCHEMA).unwrap();
        assert_eq!(scene["title"], SCENE_UPDATE);
        let mut e = SceneEntity::new(Time::from_ns(1_500_000_000), "road", "car/1".into());
        e.cubes.push(CubePrimitive {
            pose: Pose::at(1.0, 2.0, 0.75),
            size: Vector3 {
                x: 5.0,
                y: 1.8,
                z: 1.5,
            },
            color: Color::rgb(0.1, 0.2, 0.3),
        });
        e.lines.push(LinePrimitive::new(
            LineType::List,
            vec![Vector3::default(); 2],
            0.1,
            Color::rgb(1.0, 1.0, 1.0),
        ));
        e.texts.push(TextPrimitive {
            pose: Pose::at(0.0, 0.0, 2.0),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Color::rgb(1.0, 1.0, 1.0),
            text: "1".into(),
        });
        let update = SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: Time::from_ns(0),
                kind: DeletionType::All,
                id: String::new(),
            }],
            entities: vec![e],
        };
        let v = serde_json::to_value(&update).unwrap();
        assert_eq!(keys(&v), required(&scene));
        let entity_schema = &scene["properties"]["entities"]["items"];
        assert_eq!(keys(&v["entities"][0]), required(entity_schema));
        for (field, value) in [("cubes", 0), ("lines", 0), ("texts", 0)] {
            assert_eq!(
                keys(&v["entities"][0][field][value]),
                required(&entity_schema["properties"][field]["items"]),
                "{field}"
            );
        }
        assert_eq!(v["entities"][0]["timestamp"]["nsec"], 500_000_000);
        assert_eq!(v["entities"][0]["arrows"], serde_json::json!([]));
        assert_eq!(v["entities"][0]["lines"][0]["type"], 2);
        assert_eq!(v["deletions"][0]["type"], 1);
        // One schema both ways: read back, it is what was written.
        let back: SceneUpdate = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(back, update);
        let mut odd = v.clone();
        odd["entities"][0]["arrows"] = serde_json::json!([{}]);
        odd["entities"][0]["lines"][0]["type"] = serde_json::json!(7);
        assert!(serde_json::from_value::<SceneUpdate>(odd).is_err());

        let tf: serde_json::Value = serde_json::from_str(FRAME_TRANSFORMS_SCHEMA).unwrap();
        assert_eq!(tf["title"], FRAME_TRANSFORMS);
        let t = FrameTransforms {
            transforms: vec![FrameTransform {
                timestamp: Time::from_ns(0),
                parent_frame_id: "road".into(),
                child_frame_id: "car/1".into(),
                translation: Vector3::default(),
                rotation: Quaternion::IDENTITY,
            }],
        };
        let v = serde_json::to_value(&t).unwrap();
        assert_eq!(
            keys(&v["transforms"][0]),
            required(&tf["properties"]["transforms"]["items"])
        );
    }
}
