//! Trains on simple_spread (openai flavour, N = 3) and prints the all-agent summed return
//! averaged over windows of 500 episodes.
//! Run: `cargo run --release -p learners --example spread_curve [algorithm] [seed] [episodes]`.

use learners::{train, Algorithm, Settings};

fn main() {
    let mut args = std::env::args().skip(1);
    let algo: Algorithm = args
        .next()
        .unwrap_or_else(|| "maddpg".into())
        .parse()
        .expect("algorithm");
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let episodes: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(8000);
    let env =
        mpe::Env::from_args("simple_spread", mpe::Flavour::OpenAi, &[("N", "3")]).expect("env");
    let settings = Settings {
        seed,
        ..Settings::with_algorithm(algo)
    };
    let t = std::time::Instant::now();
    let (_, reports) = train(env, &settings, Some(seed), episodes).expect("train");
    let ret: Vec<f64> = reports.iter().map(|r| r.total_return).collect();
    for (w, chunk) in ret.chunks(500).enumerate() {
        println!(
            "{algo} seed {seed} episodes {}-{}: {:.1}",
            w * 500,
            w * 500 + chunk.len(),
            chunk.iter().sum::<f64>() / chunk.len() as f64
        );
    }
    println!("{algo} seed {seed}: {:.1} s", t.elapsed().as_secs_f64());
}
