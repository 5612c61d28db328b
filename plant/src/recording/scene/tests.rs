use super::*;
use shared::msg::{Command, Tick};

fn tick(k: u64) -> Record {
    Record::Tick(Tick {
        k,
        t_s: k as f64 * 0.01,
        stop: 0,
        _pad: [0; 7],
    })
}

fn sensed(k: u64, id: u32, lane: u8, changing: bool, x: f64) -> Sensed {
    Sensed {
        k,
        id,
        lane,
        changing_lane: changing as u8,
        x_front_m: x,
        speed_mps: 10.0,
        ..Sensed::default()
    }
}

fn json(m: &SceneMessage) -> serde_json::Value {
    serde_json::from_slice(&m.json).unwrap()
}

/// Feeds the paper fleet's first car through ticks 0..=20, changing lanes from
/// tick 5: returns every message.
fn run_paper(ticks: u64, change_at: u64) -> Vec<SceneMessage> {
    let fleet = Fleet::paper();
    let lane0 = fleet.cars[0].lane as u8;
    let mut scene = Scene::new(SceneSetup::of(&fleet), 0.01);
    let mut out = Vec::new();
    for k in 0..=ticks {
        scene.observe(k, &tick(k));
        let changing = k >= change_at;
        let lane = if changing { 1 - lane0 } else { lane0 };
        let x = -100.0 + k as f64 * 0.1;
        scene.observe(
            k,
            &Record::Sensed(0, sensed(k, fleet.cars[0].id, lane, changing, x)),
        );
        scene.observe(
            k,
            &Record::Command(
                0,
                Command {
                    k,
                    mode: Mode::Consensus as u8,
                    ..Command::default()
                },
            ),
        );
        out.extend(scene.drain());
    }
    scene.finish();
    out.extend(scene.drain());
    out
}

#[test]
fn cars_come_at_ten_hertz_in_log_time_order_with_the_road_first() {
    let out = run_paper(100, 1000);
    assert_eq!(out[0].topic, SceneTopic::Road);
    assert_eq!(out[1].topic, SceneTopic::Signals);
    let cars: Vec<u64> = out
        .iter()
        .filter(|m| m.topic == SceneTopic::Cars)
        .map(|m| m.time_ns)
        .collect();
    let want: Vec<u64> = (0..=10).map(|i| i * 100_000_000).collect();
    assert_eq!(cars, want);
    assert!(out.windows(2).all(|w| w[0].time_ns <= w[1].time_ns));
    let tf = out
        .iter()
        .filter(|m| m.topic == SceneTopic::Transforms)
        .count();
    assert_eq!(tf, 11);
}

#[test]
fn a_car_is_a_box_of_its_length_ahead_of_its_front_bumper_and_coloured_by_mode() {
    let fleet = Fleet::paper();
    let out = run_paper(10, 1000);
    let last = out
        .iter()
        .rev()
        .find(|m| m.topic == SceneTopic::Cars)
        .unwrap();
    let v = json(last);
    assert_eq!(v["deletions"][0]["type"], 1);
    let e = &v["entities"][0];
    assert_eq!(e["id"], format!("car/{}", fleet.cars[0].id));
    let cube = &e["cubes"][0];
    let len = fleet.cars[0].params.length_m();
    assert!((cube["size"]["x"].as_f64().unwrap() - len).abs() < 1e-12);
    let x_front = -100.0 + 10.0 * 0.1;
    assert!((cube["pose"]["position"]["x"].as_f64().unwrap() - (x_front - len / 2.0)).abs() < 1e-9);
    let blue = car_colour(VehicleKind::Cav, Some(Mode::Consensus));
    assert_eq!(cube["color"]["b"].as_f64().unwrap(), blue.b);
    assert!(e["metadata"].to_string().contains("consensus"));
}

#[test]
fn a_lane_change_moves_the_box_across_in_the_lane_change_time() {
    let fleet = Fleet::paper();
    let (w, t_change) = (fleet.road.lane_width_m, fleet.road.lane_change_s);
    let lane0 = fleet.cars[0].lane as f64;
    let ticks = (t_change / 0.01).round() as u64;
    let out = run_paper(10 + ticks + 20, 10);
    let y_at = |ns: u64| {
        let m = out
            .iter()
            .find(|m| m.topic == SceneTopic::Cars && m.time_ns == ns)
            .unwrap();
        json(m)["entities"][0]["cubes"][0]["pose"]["position"]["y"]
            .as_f64()
            .unwrap()
    };
    let from = -lane0 * w;
    let to = -(1.0 - lane0) * w;
    assert!((y_at(0) - from).abs() < 1e-9);
    // Half-way through the change, half-way across.
    let half_ns = ((10 + ticks / 2) as f64 * 0.01 * 1e9).round() as u64;
    assert_eq!(half_ns % 100_000_000, 0, "half-way is a scene tick");
    assert!((y_at(half_ns) - (from + to) / 2.0).abs() < 1e-6);
    let after_ns = (((10 + ticks + 20) / 10 * 10) as f64 * 0.01 * 1e9).round() as u64;
    assert!((y_at(after_ns) - to).abs() < 1e-9);
}

#[test]
fn the_signal_heads_change_colour_when_the_plan_does() {
    let fleet = Fleet::paper();
    let signal = fleet.signal().clone();
    let out = run_paper(9000, 100_000);
    let changes: Vec<(f64, String)> = out
        .iter()
        .filter(|m| m.topic == SceneTopic::Signals)
        .map(|m| {
            let v = json(m);
            let state = v["entities"][0]["metadata"][0]["value"]
                .as_str()
                .unwrap()
                .to_string();
            (m.time_ns as f64 / 1e9, state)
        })
        .collect();
    for (t, state) in &changes {
        assert_eq!(*state, state_name(signal.state_at(*t)), "at {t} s");
    }
    // Every phase change of the plan in 90 s is one message (plus the road's).
    let plan_changes = (1..=9000)
        .filter(|k| {
            let t = *k as f64 * 0.01;
            signal.state_at(t) != signal.state_at(t - 0.01)
        })
        .count();
    let road_repeats = out.iter().filter(|m| m.topic == SceneTopic::Road).count();
    assert!(plan_changes >= 2);
    assert!(changes.len() >= plan_changes && changes.len() <= plan_changes + road_repeats);
}

#[test]
fn a_finished_car_leaves_the_scene() {
    let fleet = Fleet::paper();
    let mut scene = Scene::new(SceneSetup::of(&fleet), 0.01);
    scene.observe(0, &tick(0));
    let mut s = sensed(0, fleet.cars[0].id, 0, false, 10.0);
    s.finished = 1;
    scene.observe(0, &Record::Sensed(0, s));
    scene.finish();
    let cars = scene.drain().find(|m| m.topic == SceneTopic::Cars).unwrap();
    assert_eq!(json(&cars)["entities"], serde_json::json!([]));
}

#[test]
fn the_delivery_ratio_counts_the_window_and_is_null_when_nothing_was_sent() {
    let fleet = Fleet::paper();
    let mut scene = Scene::new(SceneSetup::of(&fleet), 0.01);
    scene.observe(0, &tick(0));
    scene.finish();
    let d = scene
        .drain()
        .find(|m| m.topic == SceneTopic::Delivery)
        .unwrap();
    assert_eq!(json(&d)["ratio"], serde_json::Value::Null);
    scene.observe(10, &tick(10));
    let mut d = vec![Decision::default(); 4];
    d[0].delivered = 1;
    d[1].delivered = 1;
    d[2].delivered = 1;
    scene.decisions(&d);
    scene.finish();
    let m = scene
        .drain()
        .find(|m| m.topic == SceneTopic::Delivery)
        .unwrap();
    let v: Delivery = serde_json::from_slice(&m.json).unwrap();
    assert_eq!((v.delivered, v.dropped, v.ratio), (3, 1, Some(0.75)));
}
