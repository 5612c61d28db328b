//! Figures of a recording: the time-distance diagram (the paper's Fig. 9 and 10), in
//! the one drawing style ([`style`]) the sweep plots use too; and the scene topics
//! drawn from above ([`scene`]).

pub mod diagram;
pub mod labels;
pub mod scene;
pub mod style;
pub mod time_distance;
