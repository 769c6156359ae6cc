//! What `surge bench` prints: the human tables (default) or one JSON document (`--json`).

use std::fmt::Write;

use serde_json::{Value, json};

use super::{Measured, Report};

/// Bytes per second → GB/s (10⁹ bytes).
fn gb(bytes_per_second: f64) -> f64 {
    bytes_per_second / 1e9
}

/// How an entry's per-pass times were taken: `pass_timing` of `--json` (`"timestamp"` or
/// `"submission"` on the GPU, `"wall_clock"` on the CPU) and a line for humans.
fn pass_timing(e: &Measured) -> (&'static str, &'static str) {
    match e.pass_timing {
        Some(t) => (t.name(), t.describe()),
        None => ("wall_clock", "wall clock per pass inside each substep"),
    }
}

fn adapter(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({:?}, {:?}), driver {} {}",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    )
}

/// The human-readable report: the machine, the copy bandwidths, one row per case and backend, then
/// the per-pass milliseconds of each.
pub fn tables(r: &Report) -> String {
    let mut out = String::new();
    let m = &r.machine;
    let _ = writeln!(
        out,
        "machine: cpu {}, {} threads ({} logical cores)",
        m.cpu_model, m.threads, m.logical_cores
    );
    if let Some(info) = &m.gpu {
        let _ = writeln!(out, "         gpu {}", adapter(info));
    }
    for b in &r.bandwidth {
        let _ = writeln!(
            out,
            "copy bandwidth {}: {:.2} GB/s ({}, best of {} batches of {} copies)",
            b.backend,
            gb(b.copy.bytes_per_second()),
            b.method,
            b.copy.batches,
            b.copy.copies_per_batch
        );
    }
    let _ = writeln!(
        out,
        "{} timed substeps per case and backend at a fixed dt, after 1 warm-up substep and 1 profiled frame\n",
        r.substeps
    );
    let _ = writeln!(
        out,
        "{:<8} {:<4} {:>9} {:>11} {:>7} {:>7} {:>10} {:>11} {:>7} {:>10} {:>8} {:>7} {:>9}",
        "case",
        "dev",
        "particles",
        "grid",
        "fluid",
        "dt ms",
        "substeps/s",
        "ms/substep",
        "p-iter",
        "MB/substep",
        "GB/s",
        "% copy",
        "x traffic"
    );
    for e in &r.results {
        let [nx, ny, nz] = e.grid;
        let _ = writeln!(
            out,
            "{:<8} {:<4} {:>9} {:>11} {:>7} {:>7.3} {:>10.2} {:>11.2} {:>7.1} {:>10.1} {:>8.2} {:>6.1}% {:>9.1}",
            e.case.name(),
            e.backend,
            e.particles,
            format!("{nx}x{ny}x{nz}"),
            e.fluid_cells,
            e.dt * 1e3,
            e.substeps_per_second(),
            e.ms_per_substep(),
            e.iterations_per_substep(),
            e.traffic_bytes() / 1e6,
            gb(e.achieved()),
            100.0 * e.achieved() / e.bandwidth,
            e.ms_per_substep() / e.traffic_ms(),
        );
    }
    for s in &r.skipped {
        let _ = writeln!(
            out,
            "{:<8} {:<4} skipped: {}",
            s.case.name(),
            s.backend,
            s.reason
        );
    }
    if r.results.is_empty() {
        return out;
    }
    // The pressure solves' dispatches (GPU rows only): what the indirect gates saved.
    let gpu_rows: Vec<_> = r
        .results
        .iter()
        .filter(|e| e.dispatches.is_some())
        .collect();
    if !gpu_rows.is_empty() {
        let _ = writeln!(
            out,
            "\npressure-solve dispatches per substep: recorded, working, empty (zero workgroups), idle"
        );
        for e in gpu_rows {
            let per = |count: fn(&surge_gpu::DispatchCounts) -> u64| {
                e.dispatches_per_substep(count).unwrap_or(0.0)
            };
            let _ = writeln!(
                out,
                "  {:<8} {:<4} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
                e.case.name(),
                e.backend,
                per(|d| d.recorded),
                per(|d| d.working),
                per(|d| d.empty),
                per(surge_gpu::DispatchCounts::idle),
            );
        }
    }
    let _ = writeln!(out, "\nms per substep by pass, from the profiled frame");
    let mut methods: Vec<(&str, &str)> = Vec::new();
    for e in &r.results {
        let method = (e.backend, pass_timing(e).1);
        if !methods.contains(&method) {
            methods.push(method);
            let _ = writeln!(out, "  {}: {}", method.0, method.1);
        }
    }
    let heads: Vec<String> = r
        .results
        .iter()
        .map(|e| format!("{}/{}", e.case.name(), e.backend))
        .collect();
    let width = heads.iter().map(String::len).max().unwrap_or(0).max(9);
    let _ = write!(out, "{:<12}", "pass");
    for h in &heads {
        let _ = write!(out, " {h:>width$}");
    }
    let _ = writeln!(out);
    // Every pass name in first-seen order (the GPU adds `report`).
    let mut names: Vec<&str> = Vec::new();
    for e in &r.results {
        for (name, _) in &e.pass_ms {
            if !names.contains(name) {
                names.push(name);
            }
        }
    }
    for name in names.iter().copied().chain(["total"]) {
        let _ = write!(out, "{name:<12}");
        for e in &r.results {
            let ms = if name == "total" {
                Some(e.pass_ms.iter().map(|(_, ms)| ms).sum::<f64>())
            } else {
                e.pass_ms
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map(|(_, ms)| *ms)
            };
            let cell = ms.map_or_else(
                || "-".to_owned(),
                |ms| format!("{:.3}", ms / f64::from(e.profile_substeps.max(1))),
            );
            let _ = write!(out, " {cell:>width$}");
        }
        let _ = writeln!(out);
    }
    out
}

fn entry(e: &Measured) -> Value {
    let per = f64::from(e.profile_substeps.max(1));
    let passes: Vec<Value> = e
        .pass_ms
        .iter()
        .map(|&(name, ms)| {
            let bytes = e
                .traffic
                .iter()
                .find(|(n, _)| *n == name)
                .map_or(0.0, |(_, b)| *b);
            let ms = ms / per;
            json!({
                "name": name,
                "ms_per_substep": ms,
                "traffic_bytes_per_substep": bytes,
                "gb_per_s": if ms > 0.0 { bytes / (ms * 1e-3) / 1e9 } else { 0.0 },
            })
        })
        .collect();
    json!({
        "case": e.case.name(),
        "backend": e.backend,
        "particles": e.particles,
        "grid": e.grid,
        "cells": e.cells(),
        "fluid_cells": e.fluid_cells,
        "setup_ms": e.setup_ms,
        "dt_s": e.dt,
        "substeps": e.substeps,
        "seconds": e.seconds,
        "substeps_per_s": e.substeps_per_second(),
        "ms_per_substep": e.ms_per_substep(),
        "pressure_iterations_per_substep": e.iterations_per_substep(),
        "traffic_bytes_per_substep": e.traffic_bytes(),
        "achieved_gb_per_s": gb(e.achieved()),
        "bandwidth_gb_per_s": gb(e.bandwidth),
        "fraction_of_bandwidth": e.achieved() / e.bandwidth,
        "traffic_ms_at_bandwidth": e.traffic_ms(),
        "time_over_traffic_time": e.ms_per_substep() / e.traffic_ms(),
        "dispatches_recorded_per_substep": e.dispatches_per_substep(|d| d.recorded),
        "dispatches_working_per_substep": e.dispatches_per_substep(|d| d.working),
        "dispatches_empty_per_substep": e.dispatches_per_substep(|d| d.empty),
        "pass_timing": pass_timing(e).0,
        "profile": {
            "substeps": e.profile_substeps,
            "timing": pass_timing(e).1,
            "passes": passes,
        },
    })
}

/// The JSON document: every figure of the tables, plus the per-pass traffic.
pub fn json(r: &Report) -> String {
    let m = &r.machine;
    let gpu = m.gpu.as_ref().map(|info| {
        json!({
            "name": info.name,
            "backend": format!("{:?}", info.backend),
            "device_type": format!("{:?}", info.device_type),
            "driver": info.driver,
            "driver_info": info.driver_info,
        })
    });
    let bandwidth: Vec<Value> = r
        .bandwidth
        .iter()
        .map(|b| {
            json!({
                "backend": b.backend,
                "method": b.method,
                "buffer_bytes": b.copy.buffer_bytes,
                "bytes_per_copy": b.copy.bytes_per_copy(),
                "copies_per_batch": b.copy.copies_per_batch,
                "batches": b.copy.batches,
                "best_batch_seconds": b.copy.best_batch_seconds,
                "gb_per_s": gb(b.copy.bytes_per_second()),
            })
        })
        .collect();
    let skipped: Vec<Value> = r
        .skipped
        .iter()
        .map(|s| json!({"case": s.case.name(), "backend": s.backend, "reason": s.reason}))
        .collect();
    let doc = json!({
        "surge_version": env!("CARGO_PKG_VERSION"),
        "machine": {
            "cpu": {
                "model": m.cpu_model,
                "threads": m.threads,
                "logical_cores": m.logical_cores,
            },
            "gpu": gpu,
        },
        "substeps": r.substeps,
        "warmup_substeps": 1,
        "bandwidth": bandwidth,
        "results": r.results.iter().map(entry).collect::<Vec<_>>(),
        "skipped": skipped,
    });
    serde_json::to_string_pretty(&doc).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}
