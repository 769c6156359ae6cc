//! Memory limits of a run: `--max-memory SIZE`, the machine's available memory, and the
//! estimates `surge run` checks against them before allocating (exit 2 when they do not fit):
//! host memory ([`run_host_estimate`]) on either backend, device memory ([`check_device`]) on
//! the GPU backend.

use surge_core::Scene;
use surge_core::memory::MemoryEstimate;
use surge_core::scene::human_bytes;

/// Parses a memory size: plain bytes (`1048576`) or a number with a binary suffix `K`, `M`, `G`
/// or `T` (powers of 1024; `KiB`, `MB`, `GiB`… are read the same), e.g. `512M`, `4G`, `1.5G`.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let digits = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(digits);
    let unit = unit.trim().to_ascii_uppercase();
    let shift = match unit.trim_end_matches("IB").trim_end_matches('B') {
        "" => 0,
        "K" => 10,
        "M" => 20,
        "G" => 30,
        "T" => 40,
        _ => {
            return Err(format!(
                "`{text}` is not a size: use bytes or a suffix K, M, G or T (e.g. 512M, 4G)"
            ));
        }
    };
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{text}` is not a size: expected a number such as 4G or 512M"))?;
    let bytes = value * (1u64 << shift) as f64;
    if !(bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!(
            "`{text}` is not a usable size: it must be at least 1 byte"
        ));
    }
    Ok(bytes as u64)
}

/// The host budget: the smaller of `cap` (`--max-memory`) and the available memory (either may
/// be unknown).
pub fn host_budget(cap: Option<u64>, available: Option<u64>) -> Option<u64> {
    match (cap, available) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Frames of particles the writer thread holds (its queue of two, and the one being written):
/// positions and velocities, 24 bytes a particle each.
const OUTPUT_FRAMES: f64 = 3.0;

/// The host memory of `surge run`: the scene's state ([`surge_core::memory::host_estimate`] at
/// the particle capacity), the frames in the writer's hands (unless `--no-frames`) and, with
/// `--mesh`, the mesher's buffers (`mesher`, bytes). On the GPU backend the same state is built on
/// the host once, to seed and prime the grid.
pub fn run_host_estimate(scene: &Scene, frames: bool, mesher: Option<f64>) -> MemoryEstimate {
    let particles = scene.max_particles();
    let mut e = surge_core::memory::host_estimate(scene, particles);
    if frames {
        e.push("frame output", OUTPUT_FRAMES * 24.0 * particles as f64);
    }
    if let Some(bytes) = mesher {
        e.push("surface mesher", bytes);
    }
    e
}

/// Refuses (the message, for exit 2) an estimate `need` beyond `budget`, naming both.
pub fn check(
    what: &str,
    memory: &str,
    estimate: &MemoryEstimate,
    budget: Option<u64>,
    budget_name: &str,
) -> Result<(), String> {
    match budget {
        Some(b) if estimate.total() > b => Err(format!(
            "{what}: the run needs about {} of {memory} ({}), more than the {budget_name} of {}",
            human_bytes(estimate.total()),
            estimate.describe(),
            human_bytes(b)
        )),
        _ => Ok(()),
    }
}

/// Checks the GPU backend's device estimate before anything is allocated on the device: its
/// largest buffer against `max_buffer_size` and `max_storage_buffer_binding_size` (the particle
/// buffers are split into chunks that fit, the rest must fit one buffer), and the total against
/// `--max-memory` (`cap`). wgpu does not report a device's total memory, so that is not checked
/// for a hardware adapter (the message of a refusal says so); a software adapter (lavapipe)
/// allocates from host memory, so there the device estimate plus `host` must also fit the
/// available host memory (`available`).
pub fn check_device(
    scene: &Scene,
    limits: &wgpu::Limits,
    software: bool,
    ring_slots: usize,
    cap: Option<u64>,
    available: Option<u64>,
    host: &MemoryEstimate,
) -> Result<MemoryEstimate, String> {
    let particles = scene.max_particles();
    let estimate = surge_gpu::memory::device_estimate(scene, particles, limits, ring_slots);
    let largest = surge_gpu::memory::largest_buffer(scene, particles, limits);
    let bound = limits
        .max_buffer_size
        .min(limits.max_storage_buffer_binding_size);
    if largest > bound {
        return Err(format!(
            "the scene needs a GPU buffer of {} ({} device memory in all: {}), more than the device's \
             buffer limit of {} (max_buffer_size {}, max_storage_buffer_binding_size {})",
            human_bytes(largest),
            human_bytes(estimate.total()),
            estimate.describe(),
            human_bytes(bound),
            human_bytes(limits.max_buffer_size),
            human_bytes(limits.max_storage_buffer_binding_size),
        ));
    }
    let unknown = if software {
        ""
    } else {
        "; the device's total memory is unknown to wgpu"
    };
    check(
        "GPU backend",
        "device memory",
        &estimate,
        cap,
        &format!("--max-memory cap{unknown}"),
    )?;
    if software {
        let mut both = estimate.clone();
        both.parts.extend(host.parts.iter().map(|&(w, b)| (w, b)));
        check(
            "GPU backend on a software adapter (device memory is host memory)",
            "host and device memory",
            &both,
            host_budget(cap, available),
            "memory budget",
        )?;
    }
    Ok(estimate)
}

/// The test-only report `SURGE_TEST_PEAK_RSS=1`: at the end of a run, `peak rss: N bytes, host
/// estimate: M bytes` on stderr (`VmHWM` of /proc/self/status, and the run's [`run_host_estimate`]),
/// for the test that checks one against the other.
pub fn report_peak_rss(estimate: &MemoryEstimate) {
    if std::env::var_os("SURGE_TEST_PEAK_RSS").is_none() {
        return;
    }
    let text = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib = text
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok());
    if let Some(kib) = kib {
        eprintln!(
            "peak rss: {} bytes, host estimate: {} bytes ({})",
            kib * 1024,
            estimate.total(),
            estimate.describe()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_suffixes() {
        assert_eq!(parse_size("4096"), Ok(4096));
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("4G"), Ok(4 << 30));
        assert_eq!(parse_size("4GiB"), Ok(4 << 30));
        assert_eq!(parse_size("1.5k"), Ok(1536));
        assert!(parse_size("4X").is_err());
        assert!(parse_size("").is_err());
        assert!(parse_size("0").is_err());
        assert!(parse_size("-1G").is_err());
        assert_eq!(host_budget(Some(10), Some(5)), Some(5));
        assert_eq!(host_budget(Some(10), None), Some(10));
        assert_eq!(host_budget(None, Some(5)), Some(5));
    }
}
