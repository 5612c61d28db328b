//! The fleet file's checks of where cars start: no two overlap in a lane, and none
//! starts where no brake could keep it off the car ahead.

use super::tests::{FILE, assert_error, error_of, with};
use super::*;

#[test]
fn overlapping_cars() {
    // Car 3 2.1 m behind car 1 in lane a; cars are 5 m long.
    let e = assert_error(
        "distance_m = 344.0",
        "distance_m = 302.1",
        "car[2].distance_m",
        "overlap in lane a",
    );
    assert_eq!(
        e.message,
        "cars 1 and 3 overlap in lane a: fronts 2.1 m apart, but car 1, in front, is 5.0 m long"
    );
    // Just touching (5 m apart) is not an overlap (it is a start no brake can keep
    // safe, below), and lanes are independent.
    let touching = error_of(&with("distance_m = 344.0", "distance_m = 305.0"));
    assert!(!touching.message.contains("overlap"), "{touching}");
    assert!(Fleet::from_toml_str(&with("distance_m = 321.0", "distance_m = 300.0"), FILE).is_ok());
}

/// A car that starts so close behind another, and so much faster, that it could not
/// keep d_safe if the car ahead braked, however hard it braked itself, is refused at
/// its speed; slower, or farther back, it is accepted.
#[test]
fn a_start_no_brake_can_keep_safe_is_refused() {
    // Car 3 20 m behind car 1 in lane a (15 m bumper to bumper), at 14.32 m/s to
    // car 1's 13.41.
    let base = with("distance_m = 344.0", "distance_m = 320.0");
    assert!(Fleet::from_toml_str(&base, FILE).is_ok());
    // 10.5 m behind (5.5 m of room) and 4 m/s faster: no brake keeps 2 m.
    let text = with("distance_m = 344.0", "distance_m = 310.5")
        .replace("speed_mps = 14.32", "speed_mps = 17.41");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("car[2].speed_mps"), "{e}");
    assert!(
        e.message
            .starts_with("in lane a, car 3 starts 5.5 m behind car 1 at 17.41 m/s"),
        "{e}"
    );
    assert!(e.message.contains("below d_safe 2 m"), "{e}");
    assert!(e.line.is_some(), "{e}");
    // As slow as car 1 and with the room of the generator's tightest gap, it can.
    let slow = with("distance_m = 344.0", "distance_m = 315.0")
        .replace("speed_mps = 14.32", "speed_mps = 13.41");
    assert!(Fleet::from_toml_str(&slow, FILE).is_ok());
}

#[test]
fn overlap_uses_the_length_of_the_car_in_front() {
    // Car 3 (in front, at 300 m) is 8 m long; car 1 is 6 m behind it.
    let text = with(
        "distance_m = 344.0\n",
        "distance_m = 294.0\noverrides = { antenna_to_rear_m = 5.0 }\n",
    );
    let e = error_of(&text);
    assert!(e.message.starts_with("cars 3 and 1 overlap"), "{e}");
    assert!(e.message.contains("8.0 m long"), "{e}");
}
