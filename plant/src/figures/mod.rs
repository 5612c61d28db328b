//! Figures: the time-distance diagram of a recording (the paper's Fig. 9 and 10) and
//! the plots of a sweep.

pub mod diagram;
pub mod sweep;
pub mod time_distance;
