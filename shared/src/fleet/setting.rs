//! One fleet setting changed by name, for a sweep's `--vary` (`vehicle.headway_coop_s`,
//! `road.speed_limit_mps`, `flow.vehicles_per_hour`, `human.sigma`, ...).
//!
//! The setting is made on the fleet-file document the fleet writes back, and the
//! result is read again by [`Fleet::from_toml_str`]: every check a fleet file passes
//! holds for a varied fleet too, with the same messages, and no list of settable
//! fields is kept here apart from the file format's own.

use super::{Fleet, FleetError};

/// The parts of a fleet file a setting can name, by its prefix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Section {
    /// `road.<key>`: the `[road]` table.
    Road,
    /// `vehicle.<key>`: every car's parameter (`[vehicle_defaults]`, and every car's
    /// and flow's override of it).
    Vehicle,
    /// `human.<key>`: the drivers' model (`[human]`).
    Human,
    /// `flow.<key>`: every `[[flow]]`.
    Flow,
}

impl Section {
    const PREFIXES: [(&'static str, Section); 4] = [
        ("road", Section::Road),
        ("vehicle", Section::Vehicle),
        ("human", Section::Human),
        ("flow", Section::Flow),
    ];

    fn of(prefix: &str) -> Option<Section> {
        Section::PREFIXES
            .iter()
            .find(|(p, _)| *p == prefix)
            .map(|(_, s)| *s)
    }
}

/// Why a fleet setting cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingError {
    #[error("`{0}` is not a fleet setting (road.KEY, vehicle.KEY, human.KEY or flow.KEY)")]
    NotASetting(String),
    #[error("`{key}`: `vehicle_defaults` has no number `{field}` (one of: {known})")]
    UnknownVehicleField {
        key: String,
        field: String,
        known: String,
    },
    #[error("`{0}`: the fleet has no [[flow]] to set it on")]
    NoFlow(String),
    #[error("{key} = {value}: {source}")]
    Invalid {
        key: String,
        value: f64,
        #[source]
        source: Box<FleetError>,
    },
}

impl Fleet {
    /// Whether `key` names a fleet setting (by its prefix), not whether it is a
    /// valid one: [`Fleet::with_setting`] says that.
    pub fn is_setting_key(key: &str) -> bool {
        key.split_once('.')
            .is_some_and(|(prefix, _)| Section::of(prefix).is_some())
    }

    /// This fleet with `key` set to `value` everywhere it applies, checked as a fleet
    /// file is.
    pub fn with_setting(&self, key: &str, value: f64) -> Result<Fleet, SettingError> {
        let not_a_setting = || SettingError::NotASetting(key.to_string());
        let (prefix, field) = key.split_once('.').ok_or_else(not_a_setting)?;
        let section = Section::of(prefix).ok_or_else(not_a_setting)?;
        if field.is_empty() || field.contains('.') {
            return Err(not_a_setting());
        }
        // Writing a validated fleet back cannot fail; its document is a table.
        let text = toml::to_string(self).unwrap_or_default();
        let mut doc: toml::Table = toml::from_str(&text).unwrap_or_default();
        let number = toml::Value::Float(value);
        match section {
            Section::Road => set_in(&mut doc, "road", field, number),
            Section::Human => set_in(&mut doc, "human", field, number),
            Section::Vehicle => set_vehicle(&mut doc, key, field, number)?,
            Section::Flow => {
                let flows = tables(&mut doc, "flow");
                if flows.is_empty() {
                    return Err(SettingError::NoFlow(key.to_string()));
                }
                for flow in flows {
                    flow.insert(field.to_string(), number.clone());
                }
            }
        }
        // A line of the written-back document means nothing to the user: the message
        // names the key and the check.
        Fleet::from_toml_str(&doc.to_string(), "the varied fleet").map_err(|e| {
            SettingError::Invalid {
                key: key.to_string(),
                value,
                source: Box::new(FleetError {
                    line: None,
                    column: None,
                    ..e
                }),
            }
        })
    }
}

/// `doc[table][field] = value`, the table made if the document has none.
fn set_in(doc: &mut toml::Table, table: &str, field: &str, value: toml::Value) {
    if let toml::Value::Table(t) = doc
        .entry(table)
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
    {
        t.insert(field.to_string(), value);
    }
}

/// `vehicle.<field>`: the defaults' value, and every override of it (a car or flow
/// that set its own takes the swept one too). Only a number the defaults hold.
fn set_vehicle(
    doc: &mut toml::Table,
    key: &str,
    field: &str,
    value: toml::Value,
) -> Result<(), SettingError> {
    let Some(toml::Value::Table(defaults)) = doc.get_mut("vehicle_defaults") else {
        return Err(SettingError::NotASetting(key.to_string()));
    };
    if !defaults
        .get(field)
        .is_some_and(|v| v.is_float() || v.is_integer())
    {
        let known: Vec<&str> = defaults
            .iter()
            .filter(|(_, v)| v.is_float() || v.is_integer())
            .map(|(k, _)| k.as_str())
            .collect();
        return Err(SettingError::UnknownVehicleField {
            key: key.to_string(),
            field: field.to_string(),
            known: known.join(", "),
        });
    }
    defaults.insert(field.to_string(), value.clone());
    for array in ["car", "flow"] {
        for entry in tables(doc, array) {
            if let Some(toml::Value::Table(o)) = entry.get_mut("overrides")
                && o.contains_key(field)
            {
                o.insert(field.to_string(), value.clone());
            }
        }
    }
    Ok(())
}

/// The tables of the array of tables `name` (`[[car]]`, `[[flow]]`).
fn tables<'a>(doc: &'a mut toml::Table, name: &str) -> Vec<&'a mut toml::Table> {
    match doc.get_mut(name) {
        Some(toml::Value::Array(a)) => a
            .iter_mut()
            .filter_map(|v| match v {
                toml::Value::Table(t) => Some(t),
                _ => None,
            })
            .collect(),
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arterial() -> Fleet {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fleets/arterial.toml"
        ))
        .unwrap();
        Fleet::from_toml_str(&text, "arterial.toml").unwrap()
    }

    #[test]
    fn a_vehicle_setting_reaches_every_car_and_flow() {
        let mut paper = Fleet::paper();
        paper.cars[3].params.headway_coop_s = 1.2;
        let varied = paper.with_setting("vehicle.headway_coop_s", 1.5).unwrap();
        assert_eq!(varied.defaults.headway_coop_s, 1.5);
        assert!(varied.cars.iter().all(|c| c.params.headway_coop_s == 1.5));
        // Nothing else moved.
        let mut back = varied.clone();
        back.defaults.headway_coop_s = paper.defaults.headway_coop_s;
        for (b, p) in back.cars.iter_mut().zip(&paper.cars) {
            b.params.headway_coop_s = p.params.headway_coop_s;
        }
        assert_eq!(back, paper);

        let a = arterial().with_setting("vehicle.d_safe_m", 3.0).unwrap();
        assert!(a.flows.iter().all(|f| f.params.d_safe_m == 3.0));
    }

    #[test]
    fn road_flow_and_human_settings_are_made() {
        let a = arterial();
        let v = a.with_setting("road.speed_limit_mps", 15.0).unwrap();
        assert_eq!(v.road.speed_limit_mps, 15.0);
        let v = a.with_setting("flow.vehicles_per_hour", 300.0).unwrap();
        assert!(v.flows.iter().all(|f| f.vehicles_per_hour == 300.0));
        assert!(v.releases(0).len() < a.releases(0).len());
        let v = a.with_setting("human.sigma", 0.2).unwrap();
        assert_eq!(v.human.sigma, 0.2);
    }

    #[test]
    fn a_bad_setting_is_named_with_its_reason() {
        let a = arterial();
        let e = a
            .with_setting("vehicle.colour", 1.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no number `colour`") && e.contains("headway_coop_s"),
            "{e}"
        );
        let e = a.with_setting("engine.power", 1.0).unwrap_err().to_string();
        assert!(e.contains("not a fleet setting"), "{e}");
        let e = Fleet::paper()
            .with_setting("flow.vehicles_per_hour", 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no [[flow]]"), "{e}");
        // The file format's own checks, with their messages.
        let e = a
            .with_setting("road.speed_limit_mps", -1.0)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("road.speed_limit_mps = -1:"), "{e}");
        assert!(e.contains("speed_limit_mps"), "{e}");
        let e = a.with_setting("road.lanes", 1.0).unwrap_err().to_string();
        assert!(e.contains("lanes"), "{e}");
        assert!(Fleet::is_setting_key("vehicle.a_max_mps2"));
        assert!(!Fleet::is_setting_key("loss.p") && !Fleet::is_setting_key("cav_share"));
    }
}
