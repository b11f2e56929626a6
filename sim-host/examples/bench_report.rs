//! Turns the medians `cargo bench -p sim-host` left in `target/criterion` into the scaling
//! tables of `BENCHMARKS.md` and the plot `docs/benchmarks/scaling.svg`.
//!
//! ```sh
//! cargo bench -p sim-host --bench aloft
//! cargo run --release -p sim-host --example bench_report
//! ```

use std::path::{Path, PathBuf};

use sim_host::plot::{self, Chart, Series};

/// The median of one benchmark, s.
fn median_s(root: &Path, group: &str, id: &str, param: &str) -> Option<f64> {
    let file = root
        .join(group)
        .join(id)
        .join(param)
        .join("new/estimates.json");
    let text = std::fs::read_to_string(file).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(v["median"]["point_estimate"].as_f64()? * 1e-9)
}

/// The parameters a benchmark was run with (criterion's directory names), in order.
fn params(root: &Path, dir: &str) -> Vec<u64> {
    let mut v: Vec<u64> = std::fs::read_dir(root.join(dir))
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .collect()
        })
        .unwrap_or_default();
    v.sort_unstable();
    v
}

fn main() {
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let root = workspace.join("target/criterion");
    let cells = params(&root, "ara_scaling/static_1_threads");
    println!("| cells | 1 thread, s | 2 threads, s | cells/s, 1 thread | cells/s, 2 threads | speed-up |");
    println!("| ---: | ---: | ---: | ---: | ---: | ---: |");
    let mut series = vec![
        Series::line("static, 1 thread", Vec::new()),
        Series::line("static, 2 threads", Vec::new()),
        Series::line("dynamic, 2 threads", Vec::new()),
    ];
    for n in cells {
        let one = median_s(&root, "ara_scaling", "static_1_threads", &n.to_string());
        let two = median_s(&root, "ara_scaling", "static_2_threads", &n.to_string());
        let (Some(one), Some(two)) = (one, two) else {
            eprintln!(
                "no figures for {n} cells: run `cargo bench -p sim-host --bench aloft` first"
            );
            continue;
        };
        println!(
            "| {n} | {one:.4} | {two:.4} | {:.0} | {:.0} | {:.2} |",
            n as f64 / one,
            n as f64 / two,
            one / two
        );
        series[0].points.push(((n as f64).log10(), one.log10()));
        series[1].points.push(((n as f64).log10(), two.log10()));
    }
    let dynamic = params(&root, "ara_scaling/dynamic_2_threads");
    for n in dynamic {
        if let Some(t) = median_s(&root, "ara_scaling", "dynamic_2_threads", &n.to_string()) {
            println!("| {n} (dynamic) | | {t:.3} | | {:.1} | |", n as f64 / t);
            series[2].points.push(((n as f64).log10(), t.log10()));
        }
    }
    println!();
    println!("| flight at 1 kHz | wall time, s | simulated s per wall s |");
    println!("| ---: | ---: | ---: |");
    let lengths = params(&root, "flight/in_process_1khz_s");
    let mut flights = Vec::new();
    for s in lengths {
        if let Some(t) = median_s(&root, "flight", "in_process_1khz_s", &s.to_string()) {
            println!("| {s} s | {t:.3} | {:.0} |", s as f64 / t);
            flights.push((s as f64, t));
        }
    }
    let charts = [
        Chart {
            title: "ARA sweep time against cells (log10)".into(),
            x_label: "log10 cells".into(),
            y_label: "log10 wall time, s".into(),
            series,
        },
        Chart {
            title: "Flight time against flight length (in-process, 1 kHz)".into(),
            x_label: "simulated flight, s".into(),
            y_label: "wall time, s".into(),
            series: vec![Series {
                markers: true,
                ..Series::line("in-process, 1 kHz", flights)
            }],
        },
    ];
    let out = workspace.join("docs/benchmarks/scaling.svg");
    if let Some(dir) = out.parent() {
        let _ = std::fs::create_dir_all(dir);
    }
    match plot::write("out", &out, &charts) {
        Ok(()) => println!("\nwrote {}", out.display()),
        Err(e) => eprintln!("{e}"),
    }
}
