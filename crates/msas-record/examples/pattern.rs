//! Writes a test-pattern capture: `cargo run --example pattern -- SECONDS OUT`.
fn main() -> std::io::Result<()> {
    let mut args = std::env::args().skip(1);
    let seconds = args.next().and_then(|s| s.parse().ok()).unwrap_or(5);
    let out = args.next().unwrap_or_else(|| "pattern.txt".to_owned());
    let pattern = msas_wire::testing::Pattern {
        seconds,
        ..Default::default()
    };
    std::fs::write(out, msas_wire::testing::capture_bytes(&pattern))
}
