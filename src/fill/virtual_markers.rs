//! The fitted body's virtual markers (`markers_fitted.c3d`, and the donor of the body fill) for
//! every label of the fit's marker set (the labels the input lacks included, as the set places
//! them), at the input C3D's own frames over the segment, in the C3D's own (mocap) frame and
//! clock, with no gaps. Labels are the file's own spellings; the first frame is the file's frame
//! number of the segment's first frame.

use crate::body::model::{BodyModel, NUM_JOINTS, forward_kinematics, skin};
use crate::capture::Capture;
use crate::fit::SegmentFit;
use crate::math::Vec3;

/// Virtual markers of one segment on the C3D's frames.
#[derive(Debug, Clone)]
pub struct FittedMarkers {
    /// Labels (the input file's spelling where the set's label maps to one).
    pub labels: Vec<String>,
    /// Positions in the mocap frame (m), frame-major.
    pub positions_m: Vec<[f32; 3]>,
    /// Frame rate of the input C3D (Hz).
    pub rate_hz: f64,
    /// The input file's frame number of the first frame written.
    pub first_frame: u32,
    /// Frames written.
    pub frames: usize,
    /// The body part (the joint that moves it most) of each marker.
    pub parts: Vec<usize>,
}

/// The virtual markers of `fit` at the frames of the capture's C3D inside the segment, or
/// `None` when the capture has no markers, the fit no marker set, or no C3D frame falls in the
/// segment.
pub fn fitted_markers(fit: &SegmentFit, cap: &Capture, model: &BodyModel) -> Option<FittedMarkers> {
    let tracks = cap.markers.as_ref()?;
    let used = fit.marker_set.as_ref()?;
    let mut set = used.clone();
    set.markers.extend(fit.absent_markers.iter().cloned());
    let set = &set;
    let seg = &fit.segment;
    let eps = 1e-9;
    let inside: Vec<usize> = (0..tracks.data.num_frames)
        .filter(|&f| {
            let t = tracks.time_s(f);
            t >= seg.start_s - eps && t <= seg.end_s + eps
        })
        .collect();
    let (&first, &last) = (inside.first()?, inside.last()?);
    let motion = fit.motion_on_clock();
    let (at_rest, weights, joints) = fit.marker_rig(model, set, &fit.marker_offsets);
    let parts = dominant_joints(&weights.to_dense(at_rest.len()), at_rest.len());
    let (r, t) = fit.rigid();
    let mocap_from_capture = cap.calib.capture_from_mocap.inverse();
    let mut positions_m = Vec::with_capacity((last - first + 1) * set.markers.len());
    for f in first..=last {
        let pose = motion.pose_at(tracks.time_s(f) - seg.start_s);
        for p in skin(&at_rest, &weights, &forward_kinematics(&joints, &pose)) {
            let c = r * Vec3::from(p) + t;
            let m = mocap_from_capture.transform_point(&c.into());
            positions_m.push([m.x, m.y, m.z]);
        }
    }
    let labels = set
        .markers
        .iter()
        .map(|m| {
            tracks
                .labels
                .iter()
                .position(|l| *l == m.label)
                .and_then(|i| tracks.data.labels.get(i).cloned())
                .unwrap_or_else(|| m.label.clone())
        })
        .collect();
    Some(FittedMarkers {
        labels,
        positions_m,
        rate_hz: tracks.data.rate_hz,
        first_frame: tracks.data.first_frame + first as u32,
        frames: last - first + 1,
        parts,
    })
}

/// The joint with the largest weight of each of `n` dense weight rows.
fn dominant_joints(dense: &[f32], n: usize) -> Vec<usize> {
    let j = NUM_JOINTS;
    (0..n)
        .map(|i| {
            (0..j)
                .max_by(|&a, &b| dense[i * j + a].total_cmp(&dense[i * j + b]))
                .unwrap_or(0)
        })
        .collect()
}
