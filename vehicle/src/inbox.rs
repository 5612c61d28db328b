//! What a vehicle has received through the channel: the latest SPaT and MAP (before
//! any MAP, the on-board map's), and the latest BSM of every other car. Order of arrival within a tick does not matter: the
//! newest message (by its count) wins, so a run does not depend on scheduling.

use shared::msg::{Bsm, Map, PlanEntry, Spat};
use shared::signal::{GreenWindow, PhaseState};

#[derive(Debug, Clone)]
pub struct Inbox {
    pub spat: Option<Spat>,
    pub map: Option<Map>,
    /// This car's entry of the newest cluster plan heard.
    pub plan: Option<PlanEntry>,
    /// Latest BSM per sender, sorted by id (found by binary search: a car hears every
    /// other on a BSM tick); capacity fixed at start (the fleet size).
    bsms: Vec<Bsm>,
}

impl Inbox {
    pub fn with_capacity(cars: usize) -> Self {
        Self {
            spat: None,
            map: None,
            plan: None,
            bsms: Vec::with_capacity(cars),
        }
    }

    /// An inbox whose MAP, until one is heard, is the car's on-board map of the
    /// intersection (`msg_cnt` 0: the RSU's first MAP, count 1, replaces it). A car
    /// knows where the stop line is before the radio tells it; what it cannot know
    /// without a SPaT is when it may cross.
    pub fn with_onboard_map(cars: usize, onboard: Map) -> Self {
        Self {
            map: Some(Map {
                msg_cnt: 0,
                ..onboard
            }),
            ..Self::with_capacity(cars)
        }
    }

    pub fn put_spat(&mut self, s: Spat) {
        if self.spat.is_none_or(|old| s.msg_cnt > old.msg_cnt) {
            self.spat = Some(s);
        }
    }

    pub fn put_map(&mut self, m: Map) {
        if self.map.is_none_or(|old| m.msg_cnt > old.msg_cnt) {
            self.map = Some(m);
        }
    }

    pub fn put_bsm(&mut self, b: Bsm) {
        match self.bsms.binary_search_by_key(&b.id, |o| o.id) {
            Ok(i) if b.msg_cnt > self.bsms[i].msg_cnt => self.bsms[i] = b,
            Ok(_) => {}
            Err(i) => self.bsms.insert(i, b),
        }
    }

    /// Keep the entry for car `me` of the newest plan heard. (A revision that leaves
    /// a car out keeps its last entry; the RSU plans every approaching car it hears.)
    pub fn put_plan(&mut self, me: u32, e: PlanEntry) {
        if e.id == me && self.plan.is_none_or(|old| e.plan_id >= old.plan_id) {
            self.plan = Some(e);
        }
    }

    pub fn bsm_of(&self, id: u32) -> Option<&Bsm> {
        self.bsms
            .binary_search_by_key(&id, |b| b.id)
            .ok()
            .map(|i| &self.bsms[i])
    }

    pub fn bsms(&self) -> &[Bsm] {
        &self.bsms
    }

    /// The nearest car ahead in `lane` by its last BSM (antenna positions).
    pub fn predecessor(&self, lane: u8, my_antenna_x_m: f64) -> Option<&Bsm> {
        self.bsms
            .iter()
            .filter(|b| b.lane == lane && b.x_m > my_antenna_x_m)
            .min_by(|a, b| a.x_m.total_cmp(&b.x_m))
    }

    /// Length of the yellow after the green that starts at `green_start_s`, by the
    /// last SPaT (0 if it does not announce that green).
    pub fn yellow_after(&self, green_start_s: f64) -> f64 {
        let Some(spat) = &self.spat else { return 0.0 };
        let ev = &spat.events;
        ev.iter()
            .enumerate()
            .find(|(_, e)| {
                PhaseState::from_code(e.state) == Some(PhaseState::Green)
                    && (e.start_s - green_start_s).abs() < 1e-6
            })
            .and_then(|(i, _)| ev.get(i + 1))
            .filter(|n| PhaseState::from_code(n.state) == Some(PhaseState::Yellow))
            .map_or(0.0, |n| n.min_end_s - n.start_s)
    }

    /// Green windows the last SPaT announces, earliest first, into `out` (cleared).
    pub fn green_windows(&self, out: &mut Vec<GreenWindow>) {
        out.clear();
        let Some(spat) = &self.spat else { return };
        let ev = &spat.events;
        for (i, e) in ev.iter().enumerate() {
            if PhaseState::from_code(e.state) != Some(PhaseState::Green) {
                continue;
            }
            let yellow_s = ev
                .get(i + 1)
                .filter(|n| PhaseState::from_code(n.state) == Some(PhaseState::Yellow))
                .map_or(0.0, |n| n.min_end_s - n.start_s);
            out.push(GreenWindow {
                index: out.len() as u32,
                start_s: e.start_s,
                end_s: e.min_end_s,
                yellow_s,
            });
        }
    }
}
