//! Which build of the emulator made a run: a fingerprint of the three binaries
//! (`plant`, `rsu`, `vehicle`), kept in the run's manifest (never in the recording,
//! which stays a pure function of its inputs and so the same across builds that
//! behave the same). `plant sweep --resume` tells by it whether a kept run was made
//! by the build that resumes.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result};

/// The fingerprint of this build: FNV-1a (64 bit) over the three executables' bytes,
/// in hex. Written by hand: a fingerprint, not a security hash, and no crate of ours
/// has one (about 0.1 s for 120 MB, once per process).
///
/// Taken once, when a run starts (`children::check_binaries`), so that a rebuild
/// during a long run does not fail its manifest at the end; the plant's own bytes are
/// read through `/proc/self/exe`, which is this process's image even when the file
/// has been replaced since.
pub fn build_id() -> Result<String> {
    static ID: OnceLock<String> = OnceLock::new();
    if let Some(id) = ID.get() {
        return Ok(id.clone());
    }
    let mut hash = Fnv1a::new();
    let own_image = Path::new("/proc/self/exe");
    let plant = if own_image.exists() {
        own_image.to_path_buf()
    } else {
        std::env::current_exe().context("locating the plant executable")?
    };
    let binaries = [
        plant,
        super::children::sibling_binary("rsu")?,
        super::children::sibling_binary("vehicle")?,
    ];
    for path in &binaries {
        hash.bytes(&read(path)?);
    }
    Ok(ID.get_or_init(|| format!("{:016x}", hash.0)).clone())
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {} for the build id", path.display()))
}

struct Fnv1a(u64);

impl Fnv1a {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    fn new() -> Self {
        Self(Self::OFFSET)
    }

    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(Self::PRIME);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_gives_the_published_test_vectors() {
        // From the FNV reference (Fowler, Noll, Vo): "" and "a" and "foobar".
        for (text, want) in [
            ("", 0xcbf2_9ce4_8422_2325_u64),
            ("a", 0xaf63_dc4c_8601_ec8c),
            ("foobar", 0x8594_4171_f739_67e8),
        ] {
            let mut h = Fnv1a::new();
            h.bytes(text.as_bytes());
            assert_eq!(h.0, want, "{text:?}");
        }
    }
}
