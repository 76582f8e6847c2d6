//! Writes the fit's real starts (`models/motion/real_starts.safetensors`): the first training
//! cycles of each real clip of the decoder's dataset (`complete4d::fit::real_starts`).
//!
//! `cargo run --release --example real_starts -- DATASET [OUT]`, DATASET the file the README's
//! `dataset build` command writes (`data/real10k.safetensors`).

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let dataset = args
        .next()
        .ok_or_else(|| anyhow::anyhow!("usage: real_starts DATASET [OUT]"))?;
    let out = args
        .next()
        .unwrap_or_else(|| "models/motion/real_starts.safetensors".into());
    let ds = complete4d::motion::dataset::Dataset::load(std::path::Path::new(&dataset))?;
    let starts = complete4d::fit::real_starts::build(&ds)?;
    let bytes = complete4d::fit::real_starts::to_bytes(&starts)?;
    std::fs::write(&out, bytes)?;
    let clips: std::collections::BTreeSet<&String> = starts.sources.iter().collect();
    println!(
        "{} cycles of {} clips -> {out}",
        starts.coefficients.len(),
        clips.len()
    );
    Ok(())
}
