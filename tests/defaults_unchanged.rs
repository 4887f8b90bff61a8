//! Everything at its default is what it was before sensing, plant mismatch and the new
//! estimators existed: the messages of both logs of a short `compare` and the run metrics
//! of `metrics.json` hash to the digests that commit 151b8fd (the last commit without those
//! stages) produced. A digest covers every message's topic, log time and payload bytes, so
//! one flipped bit of one step fails the test.
//!
//! The digests are FNV-1a 64 (written out here: no hashing crate needed, and it is not a
//! security question). Regenerate them only for an intended change of the default run, by
//! running this test with `MILLSIM_PRINT_DIGESTS=1` and saying why in the commit.

use crate::common::{millsim, scratch, text};

use std::path::Path;

/// Digests produced by 151b8fd for `compare --duration 0.2 --transient 0.05`.
const IDPD_MESSAGES: u64 = 0x4282_2acb_7bea_a2db;
const IDPD_HC_MESSAGES: u64 = 0x5c24_4623_b880_a103;
const RUNS_JSON: u64 = 0x2d9a_d6bf_cccb_1a22;

struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, data: &[u8]) {
        for b in data {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

fn messages_digest(path: &Path) -> (u64, usize) {
    let bytes = std::fs::read(path).unwrap();
    let mut hash = Fnv::new();
    let mut count = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        hash.bytes(m.channel.topic.as_bytes());
        hash.bytes(&m.log_time.to_le_bytes());
        hash.bytes(&m.data);
        count += 1;
    }
    (hash.0, count)
}

#[test]
fn the_default_run_is_bitwise_what_it_was() {
    let dir = scratch("defaults", "compare");
    let run = millsim(&[
        "compare",
        "--duration",
        "0.2",
        "--transient",
        "0.05",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let (idpd, idpd_count) = messages_digest(&dir.join("idpd.mcap"));
    let (hc, hc_count) = messages_digest(&dir.join("idpd-hc.mcap"));
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    // serde_json's map is ordered by key, and floats print shortest-round-trip: the text is
    // a function of the values' bits.
    let runs_text = serde_json::to_string(&metrics["runs"]).unwrap();
    let mut runs = Fnv::new();
    runs.bytes(runs_text.as_bytes());
    if std::env::var_os("MILLSIM_PRINT_DIGESTS").is_some() {
        println!(
            "IDPD_MESSAGES = {idpd:#018x}\nIDPD_HC_MESSAGES = {hc:#018x}\nRUNS_JSON = {:#018x}",
            runs.0
        );
    }
    // 2000 steps, /tf at 50 Hz (10), /scene and /run/status once.
    assert_eq!((idpd_count, hc_count), (2012, 2012));
    assert_eq!(idpd, IDPD_MESSAGES, "idpd.mcap messages changed");
    assert_eq!(hc, IDPD_HC_MESSAGES, "idpd-hc.mcap messages changed");
    assert_eq!(runs.0, RUNS_JSON, "metrics.json runs changed: {runs_text}");
}
