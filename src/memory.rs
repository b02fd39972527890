//! What the process can still allocate, for the checks that refuse a run
//! before it takes more than there is: the least of the machine's
//! available memory (`MemAvailable`), the headroom under the process's
//! address-space limit (`RLIMIT_AS`, `ulimit -v`: the limit less the
//! address space already mapped) and the headroom of its memory cgroup
//! (v2 `memory.max` − `memory.current`, v1 `memory.limit_in_bytes` −
//! `memory.usage_in_bytes`, its reclaimable page cache counted as free).
//! Each is read from /proc or /sys (Linux); where none is known, nothing
//! is checked.

use crate::error::{Error, Result};

/// The memory this process can still allocate, in bytes: the least of
/// [`Available`]'s limits; `None` where none is known.
pub fn available_memory() -> Option<u64> {
    Available::now().least().map(|(b, _)| b)
}

/// The limits on new allocations, each `None` where unknown.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Available {
    /// `MemAvailable` of /proc/meminfo.
    pub machine: Option<u64>,
    /// `RLIMIT_AS` less the address space mapped now.
    pub address_space: Option<u64>,
    /// The memory cgroup's limit less its usage.
    pub cgroup: Option<u64>,
}

impl Available {
    /// The limits as they are now.
    pub fn now() -> Available {
        let read = |p: &str| std::fs::read_to_string(p).ok();
        let machine = read("/proc/meminfo").and_then(|t| parse_mem_available(&t));
        let address_space = match (read("/proc/self/limits"), read("/proc/self/status")) {
            (Some(l), Some(s)) => address_space_headroom(&l, &s),
            _ => None,
        };
        Available {
            machine,
            address_space,
            cgroup: cgroup_headroom(),
        }
    }
    /// The least limit and what it is, in words.
    pub fn least(&self) -> Option<(u64, &'static str)> {
        [
            (self.machine, "the machine's available memory"),
            (self.address_space, "its address-space limit, ulimit -v"),
            (self.cgroup, "its memory cgroup's limit"),
        ]
        .into_iter()
        .filter_map(|(b, what)| b.map(|b| (b, what)))
        .min_by_key(|&(b, _)| b)
    }
}

/// Refuses `needed` bytes for `what` (e.g. "horizon = 100000000: the LQG
/// recursion and the reduction") above [`available_memory`], with both
/// figures and the fix.
pub fn check_available(needed: u64, what: &str, fix: &str) -> Result<()> {
    match Available::now().least() {
        Some((available, limit)) if needed > available => Err(Error::TooLarge {
            what: what.to_string(),
            needed_gib: gib(needed),
            available_gib: gib(available),
            limit: limit.to_string(),
            fix: fix.to_string(),
        }),
        _ => Ok(()),
    }
}

/// Bytes of one heap-allocated n × m matrix of f64 (its entries, the
/// allocator's header and the handle), for the size estimates.
pub fn matrix_bytes(rows: usize, cols: usize) -> u64 {
    (rows as u64)
        .saturating_mul(cols as u64)
        .saturating_mul(8)
        .max(16)
        .saturating_add(16 + 40)
}

/// `MemAvailable` of a /proc/meminfo text, in bytes.
fn parse_mem_available(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut it = line.split_whitespace().skip(1);
    let value: u64 = it.next()?.parse().ok()?;
    match it.next() {
        Some("kB") => Some(value.saturating_mul(1024)),
        _ => None,
    }
}

/// The soft `RLIMIT_AS` of a /proc/self/limits text less the `VmSize` of
/// a /proc/self/status text; `None` when unlimited or unreadable.
fn address_space_headroom(limits: &str, status: &str) -> Option<u64> {
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    let soft = line
        .trim_start_matches("Max address space")
        .split_whitespace()
        .next()?;
    let limit: u64 = soft.parse().ok()?;
    let vm = status.lines().find(|l| l.starts_with("VmSize:"))?;
    let mut it = vm.split_whitespace().skip(1);
    let size: u64 = it.next()?.parse().ok()?;
    let size = match it.next() {
        Some("kB") => size.saturating_mul(1024),
        _ => return None,
    };
    Some(limit.saturating_sub(size))
}

/// The headroom of this process's memory cgroup (v2, or v1's memory
/// controller): limit − usage + reclaimable page cache; `None` when
/// unlimited or not found.
fn cgroup_headroom() -> Option<u64> {
    let cgroups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let read = |p: String| std::fs::read_to_string(p).ok();
    for line in cgroups.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        let (root, files) = if controllers.is_empty() {
            (
                "/sys/fs/cgroup",
                ["memory.max", "memory.current", "inactive_file"],
            )
        } else if controllers.split(',').any(|c| c == "memory") {
            (
                "/sys/fs/cgroup/memory",
                [
                    "memory.limit_in_bytes",
                    "memory.usage_in_bytes",
                    "total_inactive_file",
                ],
            )
        } else {
            continue;
        };
        // The cgroup's own folder, or the mount's root inside a cgroup
        // namespace (where the path is the host's).
        for dir in [format!("{root}{path}"), root.to_string()] {
            let (Some(limit), Some(usage)) = (
                read(format!("{dir}/{}", files[0])),
                read(format!("{dir}/{}", files[1])),
            ) else {
                continue;
            };
            let stat = read(format!("{dir}/memory.stat")).unwrap_or_default();
            if let Some(h) = cgroup_limit_headroom(&limit, &usage, &stat, files[2]) {
                return Some(h);
            }
            break;
        }
    }
    None
}

/// limit − usage + the reclaimable cache `cache_key` of memory.stat, from
/// the files' texts; `None` for "max" or a limit beyond 2^62 (unlimited).
fn cgroup_limit_headroom(limit: &str, usage: &str, stat: &str, cache_key: &str) -> Option<u64> {
    let limit: u64 = limit.trim().parse().ok()?;
    if limit >= 1 << 62 {
        return None;
    }
    let usage: u64 = usage.trim().parse().ok()?;
    let cache: u64 = stat
        .lines()
        .find_map(|l| {
            l.strip_prefix(cache_key)?
                .strip_prefix(' ')?
                .trim()
                .parse()
                .ok()
        })
        .unwrap_or(0);
    Some(limit.saturating_sub(usage.saturating_sub(cache)))
}

/// Bytes as GiB, for messages.
pub fn gib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 30) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_mem_available_in_kib() {
        let text = "MemTotal:       24000000 kB\nMemFree:  100 kB\nMemAvailable:   2048 kB\n";
        assert_eq!(parse_mem_available(text), Some(2048 * 1024));
        assert_eq!(parse_mem_available("MemTotal: 1 kB\n"), None);
        assert_eq!(parse_mem_available("MemAvailable: 12 MB\n"), None);
    }

    #[test]
    fn reads_the_address_space_limit_less_what_is_mapped() {
        let limits = "Limit                     Soft Limit           Hard Limit           Units     \nMax data size             unlimited            unlimited            bytes     \nMax address space         1536000000           unlimited            bytes     \n";
        let status = "Name:\tx\nVmPeak:\t  5000 kB\nVmSize:\t  4000 kB\n";
        assert_eq!(
            address_space_headroom(limits, status),
            Some(1_536_000_000 - 4000 * 1024)
        );
        let unlimited = limits.replace("1536000000", "unlimited");
        assert_eq!(address_space_headroom(&unlimited, status), None);
    }

    #[test]
    fn reads_a_cgroups_limit_less_its_usage_with_the_cache_free() {
        let stat = "anon 100\ninactive_file 300\nactive_file 50\n";
        assert_eq!(
            cgroup_limit_headroom("1000\n", "900\n", stat, "inactive_file"),
            Some(400)
        );
        assert_eq!(
            cgroup_limit_headroom("max\n", "900\n", stat, "inactive_file"),
            None
        );
        assert_eq!(
            cgroup_limit_headroom("9223372036854771712", "9", "", "total_inactive_file"),
            None
        );
        assert_eq!(
            cgroup_limit_headroom("1000", "1200", "", "inactive_file"),
            Some(0)
        );
    }

    #[test]
    fn the_least_limit_is_the_one_reported() {
        let a = Available {
            machine: Some(10),
            address_space: Some(5),
            cgroup: None,
        };
        assert_eq!(a.least(), Some((5, "its address-space limit, ulimit -v")));
        assert_eq!(Available::default().least(), None);
    }
}
