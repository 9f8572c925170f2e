//! The global pattern index (`.idx`): the input as it is, and again with its trailing
//! checksum (FNV-1a 64 of everything before it) made right, so that mutations reach the
//! parser behind the checksum test. A parsed index must read back from its own bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fn fnv1a(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325, |h, &x| (h ^ u64::from(x)).wrapping_mul(0x0100_0000_01b3))
}

fuzz_target!(|data: &[u8]| {
    let _ = canopus::matching::GlobalIndex::from_bytes(data);
    if data.len() >= 8 {
        let body = data.len() - 8;
        let mut fixed = data.to_vec();
        fixed[body..].copy_from_slice(&fnv1a(&data[..body]).to_le_bytes());
        if let Ok(idx) = canopus::matching::GlobalIndex::from_bytes(&fixed) {
            let again = canopus::matching::GlobalIndex::from_bytes(&idx.to_bytes());
            assert!(again.is_ok(), "a parsed index must read back: {again:?}");
        }
    }
});
