//! Offline tools on a recording: what `plant inspect` runs. Each reads the recording
//! through [`crate::recording::reader`] and nothing else.

pub mod compare;
pub mod corridor;
pub mod dump;
pub mod export;
pub mod metrics;
pub mod summary;
#[cfg(test)]
pub(crate) mod test_support;
pub mod trajectory;
pub mod tripinfo;
