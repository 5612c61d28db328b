//! What a vehicle has received through the channel: of the intersection ahead the
//! latest SPaT and MAP (before any MAP, the on-board map's) and its plan entry, and
//! the latest BSM of every other car. On an arterial what the car hears of the
//! intersections after that one is kept apart until it reaches them
//! ([`Inbox::advance_to`]). Order of arrival within a tick does not matter: the newest
//! message (by its count) wins, so a run does not depend on scheduling.

use shared::msg::{Bsm, Map, PlanEntry, Spat};
use shared::signal::{GreenWindow, PhaseState};

/// What the car heard of one intersection of its route.
#[derive(Debug, Clone, Copy)]
struct Heard {
    /// J2735 intersection id.
    id: u32,
    spat: Option<Spat>,
    map: Option<Map>,
    plan: Option<PlanEntry>,
}

#[derive(Debug, Clone)]
pub struct Inbox {
    /// Of the intersection ahead (the current one of the route).
    pub spat: Option<Spat>,
    pub map: Option<Map>,
    /// This car's entry of the newest cluster plan heard.
    pub plan: Option<PlanEntry>,
    /// Latest BSM per sender, sorted by id (found by binary search: a car hears every
    /// other on a BSM tick); capacity fixed at start (the fleet size).
    bsms: Vec<Bsm>,
    /// The intersections in the order the car reaches them; what is heard of the
    /// current one lives in the public fields. Empty: one intersection, whatever
    /// its id (the controllers' unit tests).
    route: Vec<Heard>,
    current: usize,
}

impl Inbox {
    pub fn with_capacity(cars: usize) -> Self {
        Self {
            spat: None,
            map: None,
            plan: None,
            bsms: Vec::with_capacity(cars),
            route: Vec::new(),
            current: 0,
        }
    }

    /// An inbox whose MAP, until one is heard, is the car's on-board map of the
    /// intersection (`msg_cnt` 0: the RSU's first MAP, count 1, replaces it). A car
    /// knows where the stop line is before the radio tells it; what it cannot know
    /// without a SPaT is when it may cross.
    pub fn with_onboard_map(cars: usize, onboard: Map) -> Self {
        Self::with_route(cars, &[onboard])
    }

    /// An inbox for a route through `onboard` (the on-board map of each
    /// intersection, in the order the car reaches them), the first one ahead.
    pub fn with_route(cars: usize, onboard: &[Map]) -> Self {
        let route: Vec<Heard> = onboard
            .iter()
            .map(|m| Heard {
                id: m.intersection_id,
                spat: None,
                map: Some(Map { msg_cnt: 0, ..*m }),
                plan: None,
            })
            .collect();
        Self {
            map: route.first().and_then(|h| h.map),
            route,
            ..Self::with_capacity(cars)
        }
    }

    /// Index in the route of the intersection ahead.
    pub fn current(&self) -> usize {
        self.current
    }

    /// The car has passed the intersection ahead: from now on `index` (of the route)
    /// is ahead, and what was heard of it is the inbox's. What was heard of the
    /// one passed is dropped.
    pub fn advance_to(&mut self, index: usize) {
        if index == self.current || index >= self.route.len() {
            return;
        }
        self.current = index;
        let h = self.route[index];
        (self.spat, self.map, self.plan) = (h.spat, h.map, h.plan);
    }

    /// Where a message of intersection `id` goes: the current one's field
    /// (`current`), the field of one further on the route (`later`), or nowhere (one
    /// already passed, or not on the route).
    fn place<T>(
        &mut self,
        id: u32,
        current: fn(&mut Self) -> &mut Option<T>,
        later: fn(&mut Heard) -> &mut Option<T>,
    ) -> Option<&mut Option<T>> {
        if self.route.is_empty() || self.route[self.current].id == id {
            return Some(current(self));
        }
        let at = self.current;
        self.route[at..].iter_mut().find(|h| h.id == id).map(later)
    }

    pub fn put_spat(&mut self, s: Spat) {
        if let Some(slot) = self.place(s.intersection_id, |i| &mut i.spat, |h| &mut h.spat)
            && slot.is_none_or(|o| s.msg_cnt > o.msg_cnt)
        {
            *slot = Some(s);
        }
    }

    pub fn put_map(&mut self, m: Map) {
        if let Some(slot) = self.place(m.intersection_id, |i| &mut i.map, |h| &mut h.map)
            && slot.is_none_or(|o| m.msg_cnt > o.msg_cnt)
        {
            *slot = Some(m);
        }
    }

    pub fn put_bsm(&mut self, b: Bsm) {
        match self.bsms.binary_search_by_key(&b.id, |o| o.id) {
            Ok(i) if b.msg_cnt > self.bsms[i].msg_cnt => self.bsms[i] = b,
            Ok(_) => {}
            Err(i) => self.bsms.insert(i, b),
        }
    }

    /// Keep the entry for car `me` of the newest plan heard of each intersection.
    /// (A revision that leaves a car out keeps its last entry; the RSU plans every
    /// approaching car it hears.)
    pub fn put_plan(&mut self, me: u32, e: PlanEntry) {
        if e.id != me {
            return;
        }
        if let Some(slot) = self.place(e.intersection_id, |i| &mut i.plan, |h| &mut h.plan)
            && slot.is_none_or(|o| e.plan_id >= o.plan_id)
        {
            *slot = Some(e);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn map(id: u32, stop_line_m: f64) -> Map {
        Map {
            intersection_id: id,
            stop_line_m,
            ..Map::default()
        }
    }

    fn spat(id: u32, msg_cnt: u32) -> Spat {
        Spat {
            intersection_id: id,
            msg_cnt,
            ..Spat::default()
        }
    }

    #[test]
    fn what_is_heard_of_the_next_intersection_waits_until_the_car_reaches_it() {
        let mut inbox = Inbox::with_route(2, &[map(1, 100.0), map(2, 350.0)]);
        assert_eq!(inbox.map.map(|m| m.stop_line_m), Some(100.0));
        inbox.put_spat(spat(2, 5));
        inbox.put_spat(spat(1, 3));
        let entry = |id, plan_id| PlanEntry {
            id: 7,
            plan_id,
            intersection_id: id,
            ..PlanEntry::default()
        };
        inbox.put_plan(7, entry(2, 4));
        inbox.put_plan(7, entry(1, 9));
        assert_eq!(
            inbox.spat.map(|s| (s.intersection_id, s.msg_cnt)),
            Some((1, 3))
        );
        assert_eq!(inbox.plan.map(|e| e.plan_id), Some(9));
        inbox.advance_to(1);
        assert_eq!(inbox.current(), 1);
        assert_eq!(
            inbox.spat.map(|s| (s.intersection_id, s.msg_cnt)),
            Some((2, 5))
        );
        assert_eq!(
            inbox.plan.map(|e| e.plan_id),
            Some(4),
            "plan ids are per RSU"
        );
        assert_eq!(
            inbox.map.map(|m| (m.stop_line_m, m.msg_cnt)),
            Some((350.0, 0))
        );
        // The intersection passed is heard no more.
        inbox.put_spat(spat(1, 30));
        inbox.put_plan(7, entry(1, 10));
        assert_eq!(inbox.spat.map(|s| s.intersection_id), Some(2));
        assert_eq!(inbox.plan.map(|e| e.intersection_id), Some(2));
    }
}
