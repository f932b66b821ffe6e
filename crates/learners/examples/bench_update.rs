//! Prints the update-round benchmark at simple_spread shapes for U = 1..4.
//! Run: `cargo run --release -p learners --example bench_update [rounds] [max U]`.

fn main() {
    let mut args = std::env::args().skip(1);
    let rounds = args.next().and_then(|s| s.parse().ok()).unwrap_or(100);
    let max_u = args.next().and_then(|s| s.parse().ok()).unwrap_or(4);
    let results = learners::bench::bench_simple_spread(max_u, rounds);
    println!(
        "gemm peak (1024² f32, 1 thread): {:.1} GFLOP/s",
        results[0].peak_gflops
    );
    for r in results {
        println!(
            "U={} agents={} rounds={}: {:.3} ms/round (mean {:.3}), {:.1} MFLOP/round, {:.1} GFLOP/s ({:.0}% of peak)",
            r.critics,
            r.agents,
            r.rounds,
            r.seconds_per_round * 1e3,
            r.mean_seconds_per_round * 1e3,
            r.flops_per_round / 1e6,
            r.gflops,
            100.0 * r.fraction_of_peak
        );
    }
    for u in 2..=max_u {
        let (one, stacked) = learners::bench::first_layer_stacking(u, 200);
        println!(
            "first layer of {u} critics (forward + weight gradient): one by one {:.1} µs, stacked {:.1} µs",
            one * 1e6,
            stacked * 1e6
        );
    }
}
