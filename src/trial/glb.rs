//! Binary glTF 2.0 (`.glb`) of a skinned, animated body: one mesh skinned to the body model's
//! joints, one animation with a rotation channel per joint and a translation channel for the
//! root, all frames as keyframes (linear). The JSON is built from the `gltf` crate's schema types
//! and packed by its GLB writer.
//!
//! The body model is linear blend skinning without pose correctives, so glTF skinning
//! reproduces its meshes exactly: joint `j`'s node has the rest offset `J_j − J_parent` as its
//! translation and the model's local rotation as its rotation; its inverse bind matrix is the
//! translation by `−J_j`. The skeleton hangs under one `capture` node whose rotation takes the
//! capture frame to glTF's axes (Y up), so viewers show the body upright while the vertex and
//! joint data stay in capture coordinates.

use gltf::json;
use json::validation::{Checked::Valid, USize64};

use crate::body::model::Pose;
use crate::math::{Mat3, na};

/// A skinned body and its animation.
#[derive(Debug, Clone)]
pub struct SkinnedAnimation<'a> {
    /// Rest vertices (m).
    pub vertices: &'a [[f32; 3]],
    /// Triangles.
    pub faces: &'a [[u32; 3]],
    /// Rest joints (m).
    pub joints: &'a [[f32; 3]],
    /// Parent of each joint.
    pub parents: &'a [Option<usize>],
    /// Joint names.
    pub names: &'a [&'a str],
    /// Four (joint, weight) pairs per vertex.
    pub skin: &'a [([u16; 4], [f32; 4])],
    /// Keyframe times (s, from 0, increasing).
    pub times_s: &'a [f32],
    /// Pose per keyframe (local rotations; root translation relative to the rest root).
    pub poses: &'a [Pose],
    /// Rotation taking the data's frame to glTF's (Y up).
    pub to_gltf: Mat3,
    /// Application data stored in the asset's `extras`.
    pub extras: serde_json::Value,
}

fn quat(m: &Mat3) -> [f32; 4] {
    let r = na::Rotation3::from_matrix_unchecked(*m);
    let q = na::UnitQuaternion::from_rotation_matrix(&r);
    [q.i, q.j, q.k, q.w]
}

/// Appends `bytes` to the buffer as a new view, 4-byte aligned.
fn view(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    bytes: &[u8],
    target: Option<json::buffer::Target>,
) -> json::Index<json::buffer::View> {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let offset = bin.len();
    bin.extend_from_slice(bytes);
    root.push(json::buffer::View {
        buffer: json::Index::new(0),
        byte_length: USize64::from(bytes.len()),
        byte_offset: Some(USize64::from(offset)),
        byte_stride: None,
        name: None,
        target: target.map(Valid),
        extensions: None,
        extras: Default::default(),
    })
}

#[allow(clippy::too_many_arguments)]
fn accessor(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    bytes: &[u8],
    count: usize,
    component: json::accessor::ComponentType,
    ty: json::accessor::Type,
    target: Option<json::buffer::Target>,
    bounds: Option<(Vec<f32>, Vec<f32>)>,
) -> json::Index<json::Accessor> {
    let v = view(root, bin, bytes, target);
    let (min, max) = match bounds {
        Some((lo, hi)) => (Some(json::Value::from(lo)), Some(json::Value::from(hi))),
        None => (None, None),
    };
    root.push(json::Accessor {
        buffer_view: Some(v),
        byte_offset: None,
        count: USize64::from(count),
        component_type: Valid(json::accessor::GenericComponentType(component)),
        extensions: None,
        extras: Default::default(),
        type_: Valid(ty),
        min,
        max,
        name: None,
        normalized: false,
        sparse: None,
    })
}

fn f32_bytes(x: impl IntoIterator<Item = f32>) -> Vec<u8> {
    x.into_iter().flat_map(f32::to_le_bytes).collect()
}

fn bounds3(p: &[[f32; 3]]) -> (Vec<f32>, Vec<f32>) {
    let mut lo = vec![f32::INFINITY; 3];
    let mut hi = vec![f32::NEG_INFINITY; 3];
    for q in p {
        for a in 0..3 {
            lo[a] = lo[a].min(q[a]);
            hi[a] = hi[a].max(q[a]);
        }
    }
    (lo, hi)
}

/// Encodes the body and its animation as GLB bytes.
///
/// # Errors
/// A message when the inputs disagree (counts, times not increasing, non-finite values).
pub fn encode_glb(a: &SkinnedAnimation) -> Result<Vec<u8>, String> {
    check(a)?;
    let mut root = json::Root {
        asset: json::Asset {
            generator: Some(format!("complete4d {}", env!("CARGO_PKG_VERSION"))),
            version: "2.0".into(),
            copyright: None,
            extensions: None,
            extras: serde_json::value::to_raw_value(&a.extras).ok(),
            min_version: None,
        },
        ..Default::default()
    };
    let mut bin: Vec<u8> = Vec::new();
    let mesh = push_mesh(&mut root, &mut bin, a);
    let (body_node, capture_node, roots) = push_skeleton(&mut root, &mut bin, a, mesh);
    push_animation(&mut root, &mut bin, a, &roots);
    root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: Some("trial".into()),
        nodes: vec![body_node, capture_node],
    });
    root.scene = Some(json::Index::new(0));
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    root.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    pack(root, bin)
}

/// The glTF JSON and its binary buffer as one GLB.
fn pack(root: json::Root, bin: Vec<u8>) -> Result<Vec<u8>, String> {
    let text = json::serialize::to_vec(&root).map_err(|e| e.to_string())?;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: std::borrow::Cow::Owned(text),
        bin: Some(std::borrow::Cow::Owned(bin)),
    };
    glb.to_vec().map_err(|e| e.to_string())
}

/// Joint `j`'s node.
fn joint_node(j: usize) -> json::Index<json::Node> {
    json::Index::new((2 + j) as u32)
}

/// The inputs agree: counts, increasing times, finite poses.
fn check(a: &SkinnedAnimation) -> Result<(), String> {
    let nj = a.joints.len();
    if a.parents.len() != nj || a.names.len() != nj {
        return Err("joints, parents and names differ in length".into());
    }
    if a.skin.len() != a.vertices.len() {
        return Err("one skin entry per vertex is needed".into());
    }
    if a.times_s.len() != a.poses.len() || a.times_s.is_empty() {
        return Err("one pose per keyframe time, at least one, is needed".into());
    }
    if a.times_s.windows(2).any(|w| w[1].is_nan() || w[1] <= w[0]) || !a.times_s[0].is_finite() {
        return Err("keyframe times must increase".into());
    }
    let finite = a.poses.iter().all(|p| {
        p.translation.iter().all(|x| x.is_finite())
            && p.rotations.iter().all(|r| r.iter().all(|x| x.is_finite()))
    });
    if !finite {
        return Err("a pose holds a non-finite value".into());
    }
    Ok(())
}

/// The skinned mesh: positions, joints, weights and indices.
fn push_mesh(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    a: &SkinnedAnimation,
) -> json::Index<json::Mesh> {
    use json::accessor::{ComponentType as C, Type as T};
    use json::buffer::Target;
    let positions = accessor(
        root,
        bin,
        &f32_bytes(a.vertices.iter().flatten().copied()),
        a.vertices.len(),
        C::F32,
        T::Vec3,
        Some(Target::ArrayBuffer),
        Some(bounds3(a.vertices)),
    );
    let joints_bytes: Vec<u8> = a
        .skin
        .iter()
        .flat_map(|(j, _)| j.iter().flat_map(|x| x.to_le_bytes()))
        .collect();
    let joints0 = accessor(
        root,
        bin,
        &joints_bytes,
        a.vertices.len(),
        C::U16,
        T::Vec4,
        Some(Target::ArrayBuffer),
        None,
    );
    let weights0 = accessor(
        root,
        bin,
        &f32_bytes(a.skin.iter().flat_map(|(_, w)| *w)),
        a.vertices.len(),
        C::F32,
        T::Vec4,
        Some(Target::ArrayBuffer),
        None,
    );
    let index_bytes: Vec<u8> = a
        .faces
        .iter()
        .flatten()
        .flat_map(|i| i.to_le_bytes())
        .collect();
    let indices = accessor(
        root,
        bin,
        &index_bytes,
        a.faces.len() * 3,
        C::U32,
        T::Scalar,
        Some(Target::ElementArrayBuffer),
        None,
    );
    let mut attributes = std::collections::BTreeMap::new();
    attributes.insert(Valid(json::mesh::Semantic::Positions), positions);
    attributes.insert(Valid(json::mesh::Semantic::Joints(0)), joints0);
    attributes.insert(Valid(json::mesh::Semantic::Weights(0)), weights0);
    root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        name: Some("body".into()),
        primitives: vec![json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(indices),
            material: None,
            mode: Valid(json::mesh::Mode::Triangles),
            targets: None,
        }],
        weights: None,
    })
}

/// The nodes (0 the skinned mesh, 1 the capture frame, 2 + j the joints, posed as the first
/// keyframe) and the skin; returns the body and capture nodes and the root joints.
fn push_skeleton(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    a: &SkinnedAnimation,
    mesh: json::Index<json::Mesh>,
) -> (json::Index<json::Node>, json::Index<json::Node>, Vec<usize>) {
    use json::accessor::{ComponentType as C, Type as T};
    let nj = a.joints.len();
    // Column-major translation by −J_j.
    let ibm = f32_bytes(a.joints.iter().flat_map(|j| {
        [
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -j[0], -j[1], -j[2], 1.0,
        ]
    }));
    let ibm = accessor(root, bin, &ibm, nj, C::F32, T::Mat4, None, None);
    let first = a.poses[0].clone();
    let body_node = root.push(json::Node {
        mesh: Some(mesh),
        skin: Some(json::Index::new(0)),
        name: Some("body".into()),
        ..Default::default()
    });
    let roots: Vec<usize> = (0..nj).filter(|&j| a.parents[j].is_none()).collect();
    let capture_node = root.push(json::Node {
        name: Some("capture".into()),
        rotation: Some(json::scene::UnitQuaternion(quat(&a.to_gltf))),
        children: Some(roots.iter().map(|&j| joint_node(j)).collect()),
        ..Default::default()
    });
    for j in 0..nj {
        let children: Vec<_> = (0..nj)
            .filter(|&c| a.parents[c] == Some(j))
            .map(joint_node)
            .collect();
        let t = translation_of(a, j, &first);
        root.push(json::Node {
            name: Some(a.names[j].to_string()),
            translation: Some(t),
            rotation: Some(json::scene::UnitQuaternion(quat(&first.rotations[j]))),
            children: (!children.is_empty()).then_some(children),
            ..Default::default()
        });
    }
    root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: Some(ibm),
        joints: (0..nj).map(joint_node).collect(),
        name: Some("body".into()),
        skeleton: roots.first().map(|&j| joint_node(j)),
    });
    (body_node, capture_node, roots)
}

/// The animation: a rotation channel per joint, a translation channel per root joint.
fn push_animation(root: &mut json::Root, bin: &mut Vec<u8>, a: &SkinnedAnimation, roots: &[usize]) {
    use json::accessor::{ComponentType as C, Type as T};
    let nj = a.joints.len();
    let t_max = *a.times_s.last().unwrap_or(&0.0);
    let input = accessor(
        root,
        bin,
        &f32_bytes(a.times_s.iter().copied()),
        a.times_s.len(),
        C::F32,
        T::Scalar,
        None,
        Some((vec![a.times_s[0]], vec![t_max])),
    );
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    let mut channel = |root: &mut json::Root,
                       bin: &mut Vec<u8>,
                       node: usize,
                       bytes: Vec<u8>,
                       ty: T,
                       path: json::animation::Property| {
        let output = accessor(root, bin, &bytes, a.times_s.len(), C::F32, ty, None, None);
        samplers.push(json::animation::Sampler {
            extensions: None,
            extras: Default::default(),
            input,
            interpolation: Valid(json::animation::Interpolation::Linear),
            output,
        });
        channels.push(json::animation::Channel {
            sampler: json::Index::new((samplers.len() - 1) as u32),
            target: json::animation::Target {
                extensions: None,
                extras: Default::default(),
                node: joint_node(node),
                path: Valid(path),
            },
            extensions: None,
            extras: Default::default(),
        });
    };
    for j in 0..nj {
        let q = f32_bytes(a.poses.iter().flat_map(|p| quat(&p.rotations[j])));
        channel(
            root,
            bin,
            j,
            q,
            T::Vec4,
            json::animation::Property::Rotation,
        );
    }
    for &j in roots {
        let t = f32_bytes(a.poses.iter().flat_map(|p| translation_of(a, j, p)));
        channel(
            root,
            bin,
            j,
            t,
            T::Vec3,
            json::animation::Property::Translation,
        );
    }
    root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        channels,
        name: Some("trial".into()),
        samplers,
    });
}

/// A joint node's translation: the rest offset to its parent, or for a root its rest position
/// plus the pose's translation.
fn translation_of(a: &SkinnedAnimation, j: usize, pose: &Pose) -> [f32; 3] {
    let p = a.joints[j];
    match a.parents[j] {
        Some(q) => {
            let q = a.joints[q];
            [p[0] - q[0], p[1] - q[1], p[2] - q[2]]
        }
        None => [
            p[0] + pose.translation.x,
            p[1] + pose.translation.y,
            p[2] + pose.translation.z,
        ],
    }
}
