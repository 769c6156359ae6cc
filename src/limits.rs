//! Host memory limits of a run: `--max-memory SIZE` and the machine's available memory.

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
