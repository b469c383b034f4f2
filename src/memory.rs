//! What this machine can give a run: the memory budget that every up-front refusal (a rig too
//! large for the dense path, an array too large to decode) compares its estimate against.

/// Memory this machine may give a run before it is refused up front, bytes: 90 % of the
/// kernel's MemAvailable (16 GiB where /proc/meminfo cannot be read).
pub fn memory_budget_bytes() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("MemAvailable:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|k| k.parse::<u64>().ok()))
        .map(|kb| kb * 1024 * 9 / 10)
        .unwrap_or(16 << 30)
}
