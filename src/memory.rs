//! Memory as Linux reports it: /proc/meminfo for the machine, and
//! /proc/self/status for this process (`None` where they cannot be read).

/// A /proc/meminfo field (e.g. "MemTotal:", "MemAvailable:") in bytes.
pub fn meminfo_bytes(key: &str) -> Option<u64> {
    let kib: u64 = field(&std::fs::read_to_string("/proc/meminfo").ok()?, key)?;
    Some(kib * 1024)
}

/// A /proc/self/status field (e.g. "VmHWM:", "VmRSS:") in KiB.
pub fn status_kib(key: &str) -> Option<f64> {
    field(&std::fs::read_to_string("/proc/self/status").ok()?, key)
}

/// This process's peak resident memory so far (VmHWM), MiB.
pub fn peak_mib() -> Option<f64> {
    status_kib("VmHWM:").map(|kib| kib / 1024.0)
}

fn field<T: std::str::FromStr>(text: &str, key: &str) -> Option<T> {
    text.lines()
        .find(|l| l.starts_with(key))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}
