//! Writes the fit's start library (`models/motion/start_library.safetensors`): χ of the typical
//! gaits of `complete4d::fit::start_library::gaits` on the shipped body model.
//!
//! `cargo run --release --example start_library [-- OUT]`

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "models/motion/start_library.safetensors".into());
    let model = complete4d::body::BodyModel::shipped()?;
    let library = complete4d::fit::start_library::build(&model)?;
    let bytes = complete4d::fit::start_library::to_bytes(&library)?;
    std::fs::write(&out, bytes)?;
    println!("{} gaits -> {out}", library.len());
    Ok(())
}
