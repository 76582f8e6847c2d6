//! The differentiable body model in burn: shape blend, forward kinematics and linear blend
//! skinning, batched over frames, with gradients with respect to β, the joint rotations and the
//! root translation (through whatever produced them: 6D vectors, a decoder, …). Training and
//! `eval recon` use it; the fit uses the plain-Rust model with analytic gradients
//! ([`crate::body::skin_grad`]).

use burn::tensor::{Device, Tensor, TensorData};

use crate::body::model::{BodyModel, NUM_BETAS, NUM_JOINTS, PARENTS};

/// A shape: rest vertices and joints.
#[derive(Debug, Clone)]
pub struct Shaped {
    /// `[V, 3]` rest vertices.
    pub vertices: Tensor<2>,
    /// `[22, 3]` rest joints.
    pub joints: Tensor<2>,
}

/// A posed skeleton.
#[derive(Debug, Clone)]
pub struct PosedSkeleton {
    /// `[F, 22, 12]` skinning transforms: the world rotation row-major, then `t_j − G_j J_j`.
    pub transforms: Tensor<3>,
    /// `[F, 22, 3]` posed joint positions.
    pub joints: Tensor<3>,
}

/// Model arrays as tensors on one device.
#[derive(Debug, Clone)]
pub struct BodyTensors {
    /// The device.
    pub device: Device,
    v_template: Tensor<2>,
    shapedirs: Tensor<2>,
    j_template: Tensor<2>,
    j_shapedirs: Tensor<2>,
    weights: Tensor<2>,
    num_vertices: usize,
}

fn tensor2(data: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, shape), device)
}

impl BodyTensors {
    /// Uploads the fitting model (all vertices).
    pub fn new(model: &BodyModel, device: &Device) -> Self {
        Self::with_vertices(model, None, device)
    }

    /// Uploads the fitting model restricted to some vertices (for coarse fitting), in the given order.
    pub fn with_vertices(model: &BodyModel, subset: Option<&[usize]>, device: &Device) -> Self {
        let all: Vec<usize>;
        let idx = match subset {
            Some(s) => s,
            None => {
                all = (0..model.num_vertices()).collect();
                &all
            }
        };
        let dense = model.weights.to_dense(model.num_vertices());
        let v: Vec<f32> = idx.iter().flat_map(|&i| model.v_template[i]).collect();
        let sd: Vec<f32> = idx
            .iter()
            .flat_map(|&i| {
                model.shapedirs[i * 3 * NUM_BETAS..(i + 1) * 3 * NUM_BETAS]
                    .iter()
                    .copied()
            })
            .collect();
        let w: Vec<f32> = idx
            .iter()
            .flat_map(|&i| dense[i * NUM_JOINTS..(i + 1) * NUM_JOINTS].iter().copied())
            .collect();
        let n = idx.len();
        Self {
            device: device.clone(),
            v_template: tensor2(v, [n, 3], device),
            shapedirs: tensor2(sd, [n * 3, NUM_BETAS], device),
            j_template: tensor2(
                model.j_template.iter().flatten().copied().collect(),
                [NUM_JOINTS, 3],
                device,
            ),
            j_shapedirs: tensor2(
                model.j_shapedirs.clone(),
                [NUM_JOINTS * 3, NUM_BETAS],
                device,
            ),
            weights: tensor2(w, [n, NUM_JOINTS], device),
            num_vertices: n,
        }
    }

    /// Tensors whose "vertices" are the 22 joints (one-hot skin weights), so that skinning them
    /// gives the posed joints.
    pub fn joints_only(model: &BodyModel, device: &Device) -> Self {
        let eye: Vec<f32> = (0..NUM_JOINTS * NUM_JOINTS)
            .map(|i| {
                if i / NUM_JOINTS == i % NUM_JOINTS {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let jt: Vec<f32> = model.j_template.iter().flatten().copied().collect();
        Self {
            device: device.clone(),
            v_template: tensor2(jt.clone(), [NUM_JOINTS, 3], device),
            shapedirs: tensor2(
                model.j_shapedirs.clone(),
                [NUM_JOINTS * 3, NUM_BETAS],
                device,
            ),
            j_template: tensor2(jt, [NUM_JOINTS, 3], device),
            j_shapedirs: tensor2(
                model.j_shapedirs.clone(),
                [NUM_JOINTS * 3, NUM_BETAS],
                device,
            ),
            weights: tensor2(eye, [NUM_JOINTS, NUM_JOINTS], device),
            num_vertices: NUM_JOINTS,
        }
    }

    /// Number of vertices these tensors hold.
    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// Rest vertices and joints of a shape.
    ///
    /// # Shapes
    /// `beta`: `[NUM_BETAS]`.
    pub fn shape(&self, beta: Tensor<1>) -> Shaped {
        let b = beta.reshape([NUM_BETAS, 1]);
        let dv = self
            .shapedirs
            .clone()
            .matmul(b.clone())
            .reshape([self.num_vertices, 3]);
        let dj = self.j_shapedirs.clone().matmul(b).reshape([NUM_JOINTS, 3]);
        Shaped {
            vertices: self.v_template.clone() + dv,
            joints: self.j_template.clone() + dj,
        }
    }

    /// The skinning weights `[V, 22]`.
    pub fn weights(&self) -> Tensor<2> {
        self.weights.clone()
    }

    /// Forward kinematics.
    ///
    /// # Shapes
    /// `rest_joints`: `[22, 3]` (shared) or `[F, 22, 3]` (per frame, as `skeleton_frames`);
    /// `rotations`: `[F, 22, 3, 3]` local rotations; `translation`: `[F, 3]`.
    pub fn skeleton(
        rest_joints: Tensor<2>,
        rotations: Tensor<4>,
        translation: Tensor<2>,
    ) -> PosedSkeleton {
        let [f, _, _, _] = rotations.dims();
        let j = rest_joints
            .reshape([1, NUM_JOINTS, 3])
            .expand([f, NUM_JOINTS, 3]);
        Self::skeleton_frames(j, rotations, translation)
    }

    /// Forward kinematics with rest joints per frame (a batch of bodies).
    ///
    /// # Shapes
    /// `rest_joints`: `[F, 22, 3]`; `rotations`: `[F, 22, 3, 3]`; `translation`: `[F, 3]`.
    pub fn skeleton_frames(
        rest_joints: Tensor<3>,
        rotations: Tensor<4>,
        translation: Tensor<2>,
    ) -> PosedSkeleton {
        let [f, _, _, _] = rotations.dims();
        let joint = |j: usize| rest_joints.clone().narrow(1, j, 1).reshape([f, 1, 3]);
        let local = |j: usize| rotations.clone().narrow(1, j, 1).reshape([f, 3, 3]);
        let mut world: Vec<Tensor<3>> = Vec::with_capacity(NUM_JOINTS);
        let mut pos: Vec<Tensor<2>> = Vec::with_capacity(NUM_JOINTS);
        for (j, parent) in PARENTS.iter().enumerate() {
            match *parent {
                None => {
                    world.push(local(j));
                    pos.push(joint(j).reshape([f, 3]) + translation.clone());
                }
                Some(p) => {
                    let g = world[p].clone().matmul(local(j));
                    let d = joint(j) - joint(p); // [F, 1, 3]
                    let moved = (world[p].clone() * d).sum_dim(2).reshape([f, 3]);
                    pos.push(pos[p].clone() + moved);
                    world.push(g);
                }
            }
        }
        let g = Tensor::stack::<4>(world, 1); // [F, 22, 3, 3]
        let t = Tensor::stack::<3>(pos, 1); // [F, 22, 3]
        let gj = (g.clone() * rest_joints.reshape([f, NUM_JOINTS, 1, 3]))
            .sum_dim(3)
            .reshape([f, NUM_JOINTS, 3]);
        let offsets = t.clone() - gj;
        let transforms = Tensor::cat(vec![g.reshape([f, NUM_JOINTS, 9]), offsets], 2);
        PosedSkeleton {
            transforms,
            joints: t,
        }
    }

    /// Rest vertices and joints of a batch of shapes.
    ///
    /// # Shapes
    /// `beta`: `[B, NUM_BETAS]` → vertices `[B, V, 3]`, joints `[B, 22, 3]`.
    pub fn shape_batch(&self, beta: Tensor<2>) -> (Tensor<3>, Tensor<3>) {
        let [b, _] = beta.dims();
        let bt = beta.transpose(); // [8, B]
        let v = self
            .shapedirs
            .clone()
            .matmul(bt.clone())
            .reshape([self.num_vertices, 3, b])
            .permute([2, 0, 1]);
        let j = self
            .j_shapedirs
            .clone()
            .matmul(bt)
            .reshape([NUM_JOINTS, 3, b])
            .permute([2, 0, 1]);
        (
            v + self.v_template.clone().reshape([1, self.num_vertices, 3]),
            j + self.j_template.clone().reshape([1, NUM_JOINTS, 3]),
        )
    }

    /// Posed vertices of a batch of sequences, each with its own shape.
    ///
    /// # Shapes
    /// `rotations`: `[B·T, 22, 3, 3]`; `translation`: `[B·T, 3]`; `beta`: `[B, NUM_BETAS]`;
    /// returns `[B, T, V, 3]`.
    pub fn forward_batch(
        &self,
        rotations: Tensor<4>,
        translation: Tensor<2>,
        beta: Tensor<2>,
        frames: usize,
    ) -> Tensor<4> {
        let [b, _] = beta.dims();
        let (v, j) = self.shape_batch(beta);
        let jf = j
            .reshape([b, 1, NUM_JOINTS, 3])
            .expand([b, frames, NUM_JOINTS, 3])
            .reshape([b * frames, NUM_JOINTS, 3]);
        let skel = Self::skeleton_frames(jf, rotations, translation);
        let p = self.num_vertices;
        let ones = Tensor::<3>::ones([b, p, 1], &v.device());
        let homog = Tensor::cat(vec![v, ones], 2); // [B, P, 4]
        let x = (self.weights.clone().reshape([1, p, NUM_JOINTS, 1]) * homog.reshape([b, p, 1, 4]))
            .reshape([b, p, NUM_JOINTS * 4]);
        let r = skel
            .transforms
            .clone()
            .narrow(2, 0, 9)
            .reshape([b, frames, NUM_JOINTS, 3, 3]);
        let o = skel
            .transforms
            .narrow(2, 9, 3)
            .reshape([b, frames, NUM_JOINTS, 3, 1]);
        let a = Tensor::cat(vec![r, o], 4)
            .permute([0, 2, 4, 1, 3])
            .reshape([b, NUM_JOINTS * 4, frames * 3]);
        x.matmul(a).reshape([b, p, frames, 3]).swap_dims(1, 2)
    }

    /// Linear blend skinning of rest points.
    ///
    /// One matrix product does it: `v[p, f, a] = Σ_(j, b) (W[p, j] · p̃[p, b]) · A_j[f, a, b]` with
    /// `p̃ = [p; 1]`, i.e. `[P, 22·4] × [22·4, F·3]`.
    ///
    /// # Shapes
    /// `points`: `[P, 3]`; `weights`: `[P, 22]`; returns `[F, P, 3]`.
    pub fn skin(points: Tensor<2>, weights: Tensor<2>, skel: &PosedSkeleton) -> Tensor<3> {
        let [f, _, _] = skel.transforms.dims();
        let [p, _] = points.dims();
        let ones = Tensor::<2>::ones([p, 1], &points.device());
        let homog = Tensor::cat(vec![points, ones], 1); // [P, 4]
        let x = (weights.reshape([p, NUM_JOINTS, 1]) * homog.reshape([p, 1, 4]))
            .reshape([p, NUM_JOINTS * 4]);
        // A as [F, 22, 3 (a), 4 (b)] → [22, 4, F, 3] → [88, F·3].
        let r = skel
            .transforms
            .clone()
            .narrow(2, 0, 9)
            .reshape([f, NUM_JOINTS, 3, 3]);
        let o = skel
            .transforms
            .clone()
            .narrow(2, 9, 3)
            .reshape([f, NUM_JOINTS, 3, 1]);
        let a = Tensor::cat(vec![r, o], 3)
            .permute([1, 3, 0, 2])
            .reshape([NUM_JOINTS * 4, f * 3]);
        x.matmul(a).reshape([p, f, 3]).swap_dims(0, 1)
    }

    /// Posed vertices and joints.
    ///
    /// # Shapes
    /// `rotations`: `[F, 22, 3, 3]`; `translation`: `[F, 3]`; `beta`: `[NUM_BETAS]`;
    /// returns vertices `[F, V, 3]` and the skeleton.
    pub fn forward(
        &self,
        rotations: Tensor<4>,
        translation: Tensor<2>,
        beta: Tensor<1>,
    ) -> (Tensor<3>, PosedSkeleton, Shaped) {
        let shaped = self.shape(beta);
        let skel = Self::skeleton(shaped.joints.clone(), rotations, translation);
        let verts = Self::skin(shaped.vertices.clone(), self.weights.clone(), &skel);
        (verts, skel, shaped)
    }
}
