//! The start library: χ of 14 typical gaits (walks at 0.8/1.4/2.0 m/s, backward, side steps,
//! runs at 2.6/3.6 m/s, walks on a handrail or carrying on the head or in front), each also
//! mirrored (left and right swapped: a capture's cycle may begin on either foot), whose codes
//! under the decoder seed the fit ([`crate::fit::starts`]). They depend on the body model and
//! the gait template only, not on the decoder, so they are computed once and shipped in
//! `models/motion/start_library.safetensors` (embedded; a test checks that it matches what
//! [`build`] computes; `cargo run --release --example start_library` writes it anew).

use std::path::Path;
use std::sync::OnceLock;

use crate::body::model::BodyModel;
use crate::error::Error;
use crate::io::tensors::TensorFile;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};
use crate::motion::gait::{ArmStyle, Direction, GaitKind, GaitParams};

/// The shipped library, embedded.
static SHIPPED: &[u8] = include_bytes!("../../models/motion/start_library.safetensors");
/// Its name in messages.
const SHIPPED_NAME: &str = "models/motion/start_library.safetensors (embedded)";

/// The gaits of the library, in order.
pub fn gaits() -> Vec<GaitParams> {
    let gait = |kind, direction, speed_m_s, arms| GaitParams {
        kind,
        direction,
        speed_m_s,
        arms,
        ..Default::default()
    };
    let swing = ArmStyle::Swing(1.0);
    use Direction::{Backward, Forward, SideLeft, SideRight};
    use GaitKind::{Run, Walk};
    vec![
        gait(Walk, Forward, 0.8, swing),
        gait(Walk, Forward, 1.4, swing),
        gait(Walk, Forward, 2.0, swing),
        gait(Walk, Backward, 0.9, swing),
        gait(Walk, SideLeft, 0.6, swing),
        gait(Walk, SideRight, 0.6, swing),
        gait(Run, Forward, 2.6, swing),
        gait(Run, Forward, 3.6, swing),
        gait(Walk, Forward, 0.8, ArmStyle::HandrailLeft),
        gait(Walk, Forward, 0.8, ArmStyle::HandrailRight),
        gait(Walk, Forward, 1.2, ArmStyle::CarryHead),
        gait(Walk, Forward, 1.2, ArmStyle::CarryFront),
        gait(Walk, Backward, 0.8, ArmStyle::CarryHead),
        gait(Walk, Backward, 0.8, ArmStyle::CarryFront),
    ]
}

/// Entries of the library: every gait of [`gaits`] as generated, then mirrored.
pub fn len() -> usize {
    2 * gaits().len()
}

/// Whether entry `i` of the library is a mirror image (the other foot leads).
pub fn is_mirrored(i: usize) -> bool {
    i % 2 == 1
}

/// χ (`[100 × 124]` each) of the library's gaits on `model`, computed: each gait of [`gaits`]
/// followed by its mirror image.
///
/// # Errors
/// The shipped gait template does not load.
pub fn build(model: &BodyModel) -> Result<Vec<Vec<f32>>, Error> {
    let template = crate::motion::gait::shipped_template()?;
    let mut out = Vec::with_capacity(len());
    for p in gaits() {
        let chi = crate::motion::dataset::generated_chi(&template, model, &p);
        let mirrored = mirror(&chi, model);
        out.push(chi);
        out.push(mirrored);
    }
    Ok(out)
}

/// χ of the mirror image of the motion `chi` (left and right swapped), on the mean body.
fn mirror(chi: &[f32], model: &BodyModel) -> Vec<f32> {
    use crate::motion::chi::{decode, encode, resample_canonical};
    let slots = decode(chi);
    let mirrored = slots.to_motion([0.0; 8]).mirrored(model);
    encode(&resample_canonical(
        &mirrored,
        model,
        0.0,
        slots.duration_s() as f64,
    ))
}

/// The library as a safetensors file (one array `chi`, `[n, 100, 124]`).
///
/// # Errors
/// An encoding failure.
pub fn to_bytes(library: &[Vec<f32>]) -> Result<Vec<u8>, Error> {
    f32_rows_to_bytes("start library", "chi", library, &[NUM_SLOTS, CHI_DIM], None)
}

/// One float32 array `name` of shape `[rows.len(), inner…]` (each row flattened) as a
/// safetensors file, with optional metadata; `what` names the file in an encoding error.
///
/// # Errors
/// An encoding failure (a row whose length is not the inner shape's).
pub(crate) fn f32_rows_to_bytes(
    what: &str,
    name: &str,
    rows: &[Vec<f32>],
    inner: &[usize],
    meta: Option<std::collections::HashMap<String, String>>,
) -> Result<Vec<u8>, Error> {
    let flat: Vec<u8> = rows
        .iter()
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let shape: Vec<usize> = std::iter::once(rows.len())
        .chain(inner.iter().copied())
        .collect();
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape, &flat)
        .map_err(|e| Error::encode(what, e))?;
    safetensors::serialize([(name.to_string(), view)], meta).map_err(|e| Error::encode(what, e))
}

/// Parses a library file.
///
/// # Errors
/// A file that is not a library of [`len`] entries.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Vec<Vec<f32>>, Error> {
    let n = len();
    let t = TensorFile::parse(bytes, path)?;
    let chi = t.f32s("chi", &[n, NUM_SLOTS, CHI_DIM])?;
    Ok(chi
        .chunks_exact(NUM_SLOTS * CHI_DIM)
        .map(<[f32]>::to_vec)
        .collect())
}

/// The shipped library (parsed once per process).
///
/// # Errors
/// Only if the embedded file is corrupt (a build problem).
pub fn shipped() -> Result<&'static [Vec<f32>], Error> {
    static LIBRARY: OnceLock<Vec<Vec<f32>>> = OnceLock::new();
    if let Some(l) = LIBRARY.get() {
        return Ok(l);
    }
    let library = parse(SHIPPED, Path::new(SHIPPED_NAME))?;
    Ok(LIBRARY.get_or_init(|| library))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_library_is_what_the_gaits_give() {
        let model = BodyModel::shipped().unwrap();
        let built = build(&model).unwrap();
        let shipped = shipped().unwrap();
        assert_eq!(built.len(), shipped.len());
        for (k, (a, b)) in built.iter().zip(shipped).enumerate() {
            let worst = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(
                worst < 1e-5,
                "gait {k} differs by {worst} from the shipped library: rerun \
                 `cargo run --release --example start_library`"
            );
        }
        let back = parse(&to_bytes(&built).unwrap(), Path::new("memory")).unwrap();
        assert_eq!(back, built);
    }

    #[test]
    fn every_gait_is_followed_by_its_mirror_image() {
        use crate::motion::chi::decode;
        let model = BodyModel::shipped().unwrap();
        let library = shipped().unwrap();
        assert_eq!(library.len(), 2 * gaits().len());
        for (k, pair) in library.chunks_exact(2).enumerate() {
            assert!(!is_mirrored(2 * k) && is_mirrored(2 * k + 1));
            let (a, b) = (decode(&pair[0]), decode(&pair[1]));
            // Left and right hips swap (joints 1 and 2), up to the mirror's sign on x.
            let differ = (a.rotations[30][1] - a.rotations[30][2]).norm();
            assert!(differ > 0.05, "gait {k}: the hips move alike");
            let m = crate::math::Mat3::from_diagonal(&crate::math::Vec3::new(-1.0, 1.0, 1.0));
            let swapped = (m * b.rotations[30][2] * m - a.rotations[30][1]).norm();
            assert!(
                swapped < 1e-3,
                "gait {k}: mirrored left hip off by {swapped}"
            );
            // Mirroring the mirror gives the gait back.
            let worst = mirror(&pair[1], &model)
                .iter()
                .zip(&pair[0])
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 5e-3, "gait {k}: mirrored twice differs by {worst}");
        }
    }
}
