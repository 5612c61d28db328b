//! Fixed-time signal plan: the phase sequence, the state at any time, and every green
//! window ahead (paper Eq. 1, generalised to all future windows; paper-notes point 1).

use serde::{Deserialize, Serialize};

/// The state of the through movement, as J2735 `MovementPhaseState` reduced to the
/// three states a fixed-time plan uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PhaseState {
    Red,
    Green,
    Yellow,
}

impl PhaseState {
    /// Wire code used in fixed-size messages (J2735: 3 = stop-and-remain, 6 =
    /// protected-movement-allowed, 8 = protected-clearance).
    pub fn code(self) -> u8 {
        match self {
            PhaseState::Red => 3,
            PhaseState::Green => 6,
            PhaseState::Yellow => 8,
        }
    }

    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            3 => Some(PhaseState::Red),
            6 => Some(PhaseState::Green),
            8 => Some(PhaseState::Yellow),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    pub state: PhaseState,
    pub duration_s: f64,
}

/// A repeating phase sequence. At `t = offset_s` the first phase starts; the plan
/// repeats with period `cycle_s()` in both directions of time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SignalPlan {
    pub offset_s: f64,
    pub phases: Vec<Phase>,
}

/// One window in which the movement may pass: `[start_s, end_s]` is green (end
/// inclusive, Eq. 18), followed by `yellow_s` of yellow.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GreenWindow {
    /// 0 for the first green window that ends after t = 0.
    pub index: u32,
    pub start_s: f64,
    pub end_s: f64,
    pub yellow_s: f64,
}

impl GreenWindow {
    /// Tolerance for "at the end of green": plans aim at `end_s` exactly, and sums of
    /// headways must not fall out of the window by a rounding error.
    pub const EPS_S: f64 = 1e-6;

    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.start_s - Self::EPS_S && t_s <= self.end_s + Self::EPS_S
    }

    /// The window a crossing belongs to: green or the yellow after it (paper-notes 9).
    pub fn contains_with_yellow(&self, t_s: f64) -> bool {
        t_s >= self.start_s - Self::EPS_S && t_s <= self.end_s + self.yellow_s + Self::EPS_S
    }
}

impl SignalPlan {
    pub fn cycle_s(&self) -> f64 {
        self.phases.iter().map(|p| p.duration_s).sum()
    }

    /// Phase index and the [start, end) of that phase instance containing `t_s`.
    fn locate(&self, t_s: f64) -> (usize, f64, f64) {
        let cycle = self.cycle_s();
        let rel = t_s - self.offset_s;
        let n = (rel / cycle).floor();
        let mut start = self.offset_s + n * cycle;
        for (i, p) in self.phases.iter().enumerate() {
            let end = start + p.duration_s;
            if t_s < end || i + 1 == self.phases.len() {
                return (i, start, end);
            }
            start = end;
        }
        unreachable!("a validated plan has at least one phase")
    }

    pub fn state_at(&self, t_s: f64) -> PhaseState {
        self.phases[self.locate(t_s).0].state
    }

    /// The current phase and the time it ends (J2735 minEndTime = maxEndTime for a
    /// fixed-time controller).
    pub fn phase_at(&self, t_s: f64) -> (PhaseState, f64) {
        let (i, _, end) = self.locate(t_s);
        (self.phases[i].state, end)
    }

    /// The next `count` phase instances starting with the one holding `t_s`:
    /// (state, start, end).
    pub fn events_from(&self, t_s: f64, count: usize) -> Vec<(PhaseState, f64, f64)> {
        self.events_after(t_s).take(count).collect()
    }

    /// [`events_from`](Self::events_from) without end and without a buffer.
    pub fn events_after(&self, t_s: f64) -> impl Iterator<Item = (PhaseState, f64, f64)> + '_ {
        let (i, start, end) = self.locate(t_s);
        std::iter::successors(Some((i, start, end)), move |&(i, _, end)| {
            let j = (i + 1) % self.phases.len();
            Some((j, end, end + self.phases[j].duration_s))
        })
        .map(move |(i, start, end)| (self.phases[i].state, start, end))
    }

    /// Green windows that end at or after `t_s`, in order, `count` of them. The
    /// yellow of a window is the yellow phase directly after its green (0 if none).
    /// Indices count from the first window ending at or after t = 0.
    pub fn green_windows_from(&self, t_s: f64, count: usize) -> Vec<GreenWindow> {
        self.green_windows_after(t_s).take(count).collect()
    }

    /// [`green_windows_from`](Self::green_windows_from) without end and without a
    /// buffer: the lockstep loops take what they need from it without allocating.
    pub fn green_windows_after(&self, t_s: f64) -> impl Iterator<Item = GreenWindow> + '_ {
        let any_green = self.phases.iter().any(|p| p.state == PhaseState::Green);
        let (first, start) = if any_green {
            (
                self.first_window_index_after(0.0),
                self.first_window_index_after(t_s),
            )
        } else {
            (0, 0)
        };
        (start..)
            .take_while(move |_| any_green)
            .map(move |k| GreenWindow {
                index: (k - first).max(0) as u32,
                ..self.window_by_cycle(k)
            })
    }

    /// The green window that a crossing at `t_s` belongs to ([start, end + yellow]),
    /// if any.
    pub fn window_of_crossing(&self, t_s: f64) -> Option<GreenWindow> {
        let lookback = self.cycle_s();
        self.green_windows_after(t_s - lookback)
            .take(3)
            .find(|w| w.contains_with_yellow(t_s))
    }

    /// Windows are numbered by cycle; this plan's green phases per cycle are counted
    /// as consecutive windows. Returns the global number of the first window whose
    /// green ends at or after `t_s`.
    fn first_window_index_after(&self, t_s: f64) -> i64 {
        let per_cycle = self.greens_per_cycle() as i64;
        let cycle = self.cycle_s();
        let mut k = ((t_s - self.offset_s) / cycle).floor() as i64 * per_cycle - per_cycle;
        loop {
            let w = self.window_by_cycle(k);
            if w.end_s + GreenWindow::EPS_S >= t_s {
                return k;
            }
            k += 1;
        }
    }

    fn greens_per_cycle(&self) -> usize {
        self.phases
            .iter()
            .filter(|p| p.state == PhaseState::Green)
            .count()
    }

    fn window_by_cycle(&self, k: i64) -> GreenWindow {
        let per_cycle = self.greens_per_cycle() as i64;
        let cycle_no = k.div_euclid(per_cycle);
        let which = k.rem_euclid(per_cycle) as usize;
        let mut start = self.offset_s + cycle_no as f64 * self.cycle_s();
        let mut seen = 0;
        let n = self.phases.len();
        for i in 0..n {
            let p = self.phases[i];
            if p.state == PhaseState::Green {
                if seen == which {
                    let next = self.phases[(i + 1) % n];
                    let yellow_s = if next.state == PhaseState::Yellow {
                        next.duration_s
                    } else {
                        0.0
                    };
                    return GreenWindow {
                        index: 0,
                        start_s: start,
                        end_s: start + p.duration_s,
                        yellow_s,
                    };
                }
                seen += 1;
            }
            start += p.duration_s;
        }
        unreachable!("greens_per_cycle counted a green that is not there")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> SignalPlan {
        SignalPlan {
            offset_s: 0.0,
            phases: vec![
                Phase {
                    state: PhaseState::Red,
                    duration_s: 27.0,
                },
                Phase {
                    state: PhaseState::Green,
                    duration_s: 8.0,
                },
                Phase {
                    state: PhaseState::Yellow,
                    duration_s: 2.0,
                },
            ],
        }
    }

    #[test]
    fn paper_windows_are_27_35_and_64_72() {
        let w = paper().green_windows_from(0.0, 3);
        assert_eq!((w[0].start_s, w[0].end_s, w[0].index), (27.0, 35.0, 0));
        assert_eq!((w[1].start_s, w[1].end_s, w[1].index), (64.0, 72.0, 1));
        assert_eq!((w[2].start_s, w[2].end_s, w[2].index), (101.0, 109.0, 2));
        assert_eq!(w[0].yellow_s, 2.0);
    }

    #[test]
    fn windows_from_inside_green_start_with_the_current_one() {
        let w = paper().green_windows_from(30.0, 2);
        assert_eq!((w[0].start_s, w[0].index), (27.0, 0));
        let w = paper().green_windows_from(36.0, 1);
        assert_eq!((w[0].start_s, w[0].index), (64.0, 1));
    }

    #[test]
    fn states_follow_the_plan() {
        let p = paper();
        assert_eq!(p.state_at(0.0), PhaseState::Red);
        assert_eq!(p.state_at(26.99), PhaseState::Red);
        assert_eq!(p.state_at(27.0), PhaseState::Green);
        assert_eq!(p.state_at(35.5), PhaseState::Yellow);
        assert_eq!(p.state_at(37.0), PhaseState::Red);
        assert_eq!(p.phase_at(10.0), (PhaseState::Red, 27.0));
    }

    #[test]
    fn crossing_in_yellow_belongs_to_the_window() {
        let p = paper();
        assert_eq!(p.window_of_crossing(35.01).map(|w| w.index), Some(0));
        assert_eq!(p.window_of_crossing(36.9).map(|w| w.index), Some(0));
        assert_eq!(p.window_of_crossing(40.0), None);
        assert_eq!(p.window_of_crossing(64.0).map(|w| w.index), Some(1));
    }

    #[test]
    fn offset_shifts_windows() {
        let mut p = paper();
        p.offset_s = -20.0; // green from 7 s
        let w = p.green_windows_from(0.0, 1);
        assert_eq!((w[0].start_s, w[0].end_s), (7.0, 15.0));
    }

    #[test]
    fn events_follow_in_order() {
        let e = paper().events_from(30.0, 3);
        assert_eq!(e[0], (PhaseState::Green, 27.0, 35.0));
        assert_eq!(e[1], (PhaseState::Yellow, 35.0, 37.0));
        assert_eq!(e[2], (PhaseState::Red, 37.0, 64.0));
    }
}
