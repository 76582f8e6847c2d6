#!/usr/bin/env python3
"""Export complete4d's body models from Anny (PyPI `anny` 0.6.2, Apache-2.0 code, CC0 MakeHuman assets).

Run once; the output under models/body/ is committed:

    tools/setup_export_env.sh            # creates .venv-export (about 6 GB, torch)
    ANNY_CACHE_DIR=/tmp/anny-cache .venv-export/bin/python tools/export_body_model.py
    .venv-export/bin/python tools/export_body_model.py --markers-only   # marker sets alone, on the shipped model

Never uses Anny's `smpl`/`smplx` topologies (they download non-commercial data).

Writes models/body/:
  fitting.safetensors + fitting.json   the fitting model: remeshed watertight ~6.9k-vertex mesh, 8-dim PCA
                                       shape space (beta ~ N(0, I) on the adult prior), rest joints linear in
                                       beta, 22 SMPL-ordered joints, top-4 skin weights, phenotype -> beta map
  truth.safetensors + truth.json       Anny's exact 6-phenotype shape model on the same mesh (float16 blendshapes)
  reference.safetensors                Anny's own vertices/joints for random phenotypes and walking-like poses
  markers/*.toml                       marker sets placed by anatomical rules on the mean shape
  MODEL_CARD.md, markers.png, ATTRIBUTION, LICENSE-anny-Apache-2.0.txt, LICENSE-MPFB2-assets-CC0-1.0.md

Conventions: metres, Z up, the subject faces -Y, +X is the subject's left. Local joint rotations are
expressed in the rest-pose world axes (SMPL style): G_0 = L_0, G_j = G_parent L_j.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch

SEED = 20261212
JOINTS = [
    ("pelvis", "root"),
    ("left_hip", "upperleg01.L"),
    ("right_hip", "upperleg01.R"),
    ("spine1", "spine03"),
    ("left_knee", "lowerleg01.L"),
    ("right_knee", "lowerleg01.R"),
    ("spine2", "spine02"),
    ("left_ankle", "foot.L"),
    ("right_ankle", "foot.R"),
    ("spine3", "spine01"),
    ("left_foot", "toes.L"),  # synthetic: merge of the five toeN-1 chains
    ("right_foot", "toes.R"),
    ("neck", "neck01"),
    ("left_collar", "clavicle.L"),
    ("right_collar", "clavicle.R"),
    ("head", "head"),
    ("left_shoulder", "upperarm01.L"),
    ("right_shoulder", "upperarm01.R"),
    ("left_elbow", "lowerarm01.L"),
    ("right_elbow", "lowerarm01.R"),
    ("left_wrist", "wrist.L"),
    ("right_wrist", "wrist.R"),
]
SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
PHENOTYPES = ["gender", "age", "muscle", "weight", "height", "proportions"]
# Order of the 26 variation weights that the phenotype blendshapes are products of.
VARIATIONS = [
    ("race", ["african", "asian", "caucasian"]),
    ("gender", ["male", "female"]),
    ("age", ["newborn", "baby", "child", "young", "old"]),
    ("muscle", ["minmuscle", "averagemuscle", "maxmuscle"]),
    ("weight", ["minweight", "averageweight", "maxweight"]),
    ("height", ["minheight", "maxheight"]),
    ("proportions", ["idealproportions", "uncommonproportions"]),
    ("cupsize", ["mincup", "averagecup", "maxcup"]),
    ("firmness", ["minfirmness", "averagefirmness", "maxfirmness"]),
]


def log(*a):
    print(f"[{time.strftime('%H:%M:%S')}]", *a, flush=True)


# ----------------------------------------------------------------------------------------------
# Mesh and Anny model on it
# ----------------------------------------------------------------------------------------------


def build_models(target_len: float):
    import anny
    import pymeshlab
    from anny.models.model_transforms import apply_retopology_from_mesh

    src = anny.Anny(topology="notoes")
    data = src.to_model_data()
    V0 = src.template_vertices.detach().cpu().numpy().astype(np.float64)
    F0 = np.asarray(src.faces.detach().cpu().numpy(), dtype=np.int64)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V0, F0))
    ms.meshing_isotropic_explicit_remeshing(
        targetlen=pymeshlab.PureValue(target_len),
        iterations=10,
        featuredeg=180,
        checksurfdist=True,
        maxsurfdist=pymeshlab.PureValue(0.001),
    )
    mesh = ms.current_mesh()
    pts = torch.tensor(mesh.vertex_matrix(), dtype=src.template_vertices.dtype)
    tris = torch.tensor(mesh.face_matrix(), dtype=torch.int64)
    new = apply_retopology_from_mesh(
        data,
        target_vertices=pts,
        target_faces=tris,
        source_vertices=src.template_vertices,
        source_faces=src.faces,
        symmetry_axis=0,
    )
    model = anny.Anny.from_model_data(
        new,
        pose_parameterization="local-ref",
        bone_orientation="cached",
        root_identity_orientation=False,
    )
    model = model.to(dtype=torch.float64)
    return anny, model


def coefficients(model, ph: torch.Tensor) -> torch.Tensor:
    z = torch.zeros((ph.shape[0], 0), dtype=ph.dtype)
    return model._get_phenotype_blendshape_coefficients(ph, z, z)


def blend_weights(anny, model, ph: torch.Tensor) -> torch.Tensor:
    from anny.models.phenotype import phenotype_blendshape_weights

    return phenotype_blendshape_weights(
        ph, model.phenotype_labels, model.anchors, model.stacked_phenotype_blend_shapes_mask, extrapolate=False
    )


def joint_fold(model):
    """Kept joint index of every Anny bone (nearest kept ancestor; toe bones -> the merged foot joint)."""
    labels = list(model.bone_labels)
    parents = [int(p) for p in model.bone_parents]
    kept = {b: j for j, (_, b) in enumerate(JOINTS)}
    fold = []
    for i, name in enumerate(labels):
        if name.startswith("toe"):
            fold.append(10 if name.endswith(".L") else 11)
            continue
        k = i
        while labels[k] not in kept:
            k = parents[k]
            if k < 0:
                raise RuntimeError(f"bone {name} has no kept ancestor")
        fold.append(kept[labels[k]])
    # The parent tree of the kept joints must be SMPL's.
    for j, (_, b) in enumerate(JOINTS):
        if b.startswith("toes"):
            continue
        p = parents[labels.index(b)]
        while p >= 0 and labels[p] not in kept:
            p = parents[p]
        want = SMPL_PARENTS[j]
        got = kept[labels[p]] if p >= 0 else -1
        if got != want:
            raise RuntimeError(f"joint {JOINTS[j][0]}: parent {got}, SMPL says {want}")
    toe_heads = {
        side: [labels.index(f"toe{n}-1.{side}") for n in range(1, 6)] for side in ("L", "R")
    }
    return np.array(fold), toe_heads


def joints_from_heads(heads: np.ndarray, model, toe_heads) -> np.ndarray:
    """(..., 104, 3) bone heads -> (..., 22, 3) joints."""
    labels = list(model.bone_labels)
    out = []
    for j, (_, b) in enumerate(JOINTS):
        if b == "toes.L":
            out.append(heads[..., toe_heads["L"], :].mean(axis=-2))
        elif b == "toes.R":
            out.append(heads[..., toe_heads["R"], :].mean(axis=-2))
        else:
            out.append(heads[..., labels.index(b), :])
    return np.stack(out, axis=-2)


# ----------------------------------------------------------------------------------------------
# Linear blend skinning (numpy reference of what the Rust side implements)
# ----------------------------------------------------------------------------------------------


def fk(L: np.ndarray, J: np.ndarray, transl: np.ndarray):
    """L (F,22,3,3) local rotations, J (22,3) rest joints, transl (F,3) -> G (F,22,3,3), A (F,22,3,4), posed joints."""
    F = L.shape[0]
    G = np.zeros((F, 22, 3, 3))
    t = np.zeros((F, 22, 3))
    for j in range(22):
        p = SMPL_PARENTS[j]
        if p < 0:
            G[:, j] = L[:, j]
            t[:, j] = J[j] + transl
        else:
            G[:, j] = G[:, p] @ L[:, j]
            t[:, j] = t[:, p] + np.einsum("fab,b->fa", G[:, p], J[j] - J[p])
    A = np.concatenate([G, (t - np.einsum("fjab,jb->fja", G, J))[..., None]], axis=-1)
    return G, A, t


def lbs(L, J, transl, v_rest, W):
    """W (V,22) dense weights. Returns (F,V,3) posed vertices and posed joints."""
    _, A, t = fk(L, J, transl)
    T = np.einsum("vj,fjab->fvab", W, A)
    v = np.einsum("fvab,vb->fva", T[..., :3], v_rest) + T[..., 3]
    return v, t


def anny_posed(anny_model, ph: torch.Tensor, L: np.ndarray, transl: np.ndarray, fold: np.ndarray):
    """Anny's own vertices for SMPL-style local rotations L (B,22,3,3): world-orient parameterization with
    D_b = G_fold(b) R_b, d_root = h_root + transl."""
    B = ph.shape[0]
    nb = len(anny_model.bone_labels)
    ident = torch.eye(4, dtype=torch.float64).expand(B, nb, 4, 4).clone()
    rest = anny_model(pose_parameters=ident, phenotype_kwargs=ph)
    R = rest["rest_bone_poses"][..., :3, :3].numpy()
    h = rest["rest_bone_heads"].numpy()
    out_v, out_j = [], []
    for i in range(B):
        Ji = h[i, 0]
        # World rotations of the kept joints (the FK of the 22-joint tree).
        G = np.zeros((22, 3, 3))
        for j in range(22):
            p = SMPL_PARENTS[j]
            G[j] = L[i, j] if p < 0 else G[p] @ L[i, j]
        D = np.tile(np.eye(4), (nb, 1, 1))
        for b in range(nb):
            D[b, :3, :3] = G[fold[b]] @ R[i, b]
        D[0, :3, 3] = Ji + transl[i]
        o = anny_model(
            pose_parameters=torch.tensor(D[None]), phenotype_kwargs=ph[i : i + 1], pose_parameterization="world-orient"
        )
        out_v.append(o["vertices"][0].numpy())
        out_j.append(o["bone_poses"][0, :, :3, 3].numpy())
    return np.stack(out_v), np.stack(out_j), rest


# ----------------------------------------------------------------------------------------------
# Poses
# ----------------------------------------------------------------------------------------------


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


# Per-joint maximum angle (degrees) of the walking-like random poses used for verification.
MAX_DEG = {
    "pelvis": 20, "left_hip": 40, "right_hip": 40, "spine1": 10, "left_knee": 60, "right_knee": 60,
    "spine2": 10, "left_ankle": 20, "right_ankle": 20, "spine3": 10, "left_foot": 20, "right_foot": 20,
    "neck": 15, "left_collar": 10, "right_collar": 10, "head": 15, "left_shoulder": 35, "right_shoulder": 35,
    "left_elbow": 60, "right_elbow": 60, "left_wrist": 25, "right_wrist": 25,
}


def random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    L = np.zeros((22, 3, 3))
    for j, (name, _) in enumerate(JOINTS):
        if name in ("left_foot", "right_foot"):
            axis = np.array([1.0, 0.0, 0.0])  # toe flexion only: the merged toe joint's realistic motion
        else:
            axis = rng.normal(size=3)
        ang = np.deg2rad(MAX_DEG[name]) * rng.uniform(0.3, 1.0) * rng.choice([-1, 1])
        L[j] = axis_angle(axis, ang)
    transl = rng.uniform(-1.0, 1.0, size=3)
    return L, transl


# ----------------------------------------------------------------------------------------------
# Marker sets: anatomical landmarks found by casting rays at the mean-shape rest mesh
# ----------------------------------------------------------------------------------------------

LEFT, RIGHT, FRONT, BACK, UP, DOWN = (
    np.array([1.0, 0, 0]), np.array([-1.0, 0, 0]), np.array([0, -1.0, 0]),
    np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([0, 0, -1.0]),
)
SKIN = 0.0095  # 14 mm marker: 7 mm radius + 2.5 mm base
HEADBAND = 0.015
WAND = 0.07  # Helen Hayes thigh/shank wands


def jn(name):
    return [n for n, _ in JOINTS].index(name)


def landmark_rules():
    """label -> (description, origin(J) -> point, direction, offset_m). Sides: (L, R) pairs generated below."""
    def lerp(a, b, t):
        return lambda J: J[jn(a)] + t * (J[jn(b)] - J[jn(a)])

    def at(a, off=(0.0, 0.0, 0.0), scale_from=None):
        return lambda J: J[jn(a)] + np.array(off)

    def side(s):
        return "left" if s == "L" else "right"

    def lat(s):
        return LEFT if s == "L" else RIGHT

    rules = {}
    # Trunk and head (midline).
    rules["HEAD"] = ("top of the head (vertex)", lambda J: J[jn("head")] + np.array([0, 0.0, 0.05]), UP, HEADBAND)
    rules["THEA"] = rules["HEAD"]
    rules["FHEA"] = ("forehead, above the nasion", lambda J: J[jn("head")] + np.array([0, 0, 0.07]), FRONT, HEADBAND)
    rules["RHEA"] = ("back of the head (occiput)", lambda J: J[jn("head")] + np.array([0, 0, 0.06]), BACK, HEADBAND)
    rules["C7"] = ("spinous process of C7", lambda J: J[jn("neck")] + np.array([0, 0, -0.01]), BACK, SKIN)
    rules["T10"] = ("spinous process of T10", lambda J: J[jn("spine2")], BACK, SKIN)
    rules["CLAV"] = ("jugular notch of the sternum", lambda J: 0.5 * (J[jn("left_collar")] + J[jn("right_collar")]) + np.array([0, 0, -0.02]), FRONT, SKIN)
    rules["STRN"] = ("xiphoid process of the sternum", lambda J: J[jn("spine3")] + np.array([0, 0, -0.06]), FRONT, SKIN)
    rules["RBAK"] = ("right scapula (asymmetry marker)", lambda J: J[jn("right_collar")] + np.array([-0.03, 0, -0.10]), BACK, SKIN)
    rules["ROFF"] = ("right scapula offset marker", lambda J: J[jn("right_collar")] + np.array([-0.04, 0, -0.12]), BACK, SKIN)
    rules["SACR"] = ("sacrum, midway between the PSIS", lambda J: J[jn("pelvis")] + np.array([0, 0, 0.0]), BACK, SKIN)
    rules["VSAC"] = rules["SACR"]
    for s in ("L", "R"):
        x = 1.0 if s == "L" else -1.0
        hip, knee, ankle, foot = f"{side(s)}_hip", f"{side(s)}_knee", f"{side(s)}_ankle", f"{side(s)}_foot"
        sho, elb, wri, col = f"{side(s)}_shoulder", f"{side(s)}_elbow", f"{side(s)}_wrist", f"{side(s)}_collar"
        rules[f"{s}FHD"] = ("front of the head, above the temple", lambda J, x=x: J[jn("head")] + np.array([0.045 * x, 0, 0.06]), FRONT, HEADBAND)
        rules[f"{s}BHD"] = ("back of the head, same height as the front markers", lambda J, x=x: J[jn("head")] + np.array([0.045 * x, 0, 0.06]), BACK, HEADBAND)
        rules[f"{s}SHO"] = ("acromio-clavicular joint", lerp(col, sho, 0.8), UP, SKIN)
        rules[f"{s}UPA"] = ("upper arm, lateral, between shoulder and elbow", lerp(sho, elb, 0.55), lat(s), SKIN)
        rules[f"{s}ELB"] = ("lateral epicondyle of the humerus", lambda J, e=elb: J[jn(e)], lat(s), SKIN)
        rules[f"{s}FRM"] = ("forearm, lateral, between elbow and wrist", lerp(elb, wri, 0.5), lat(s), SKIN)
        rules[f"{s}WRA"] = ("wrist bar, thumb side (radial styloid)", lambda J, w=wri: J[jn(w)], UP, SKIN)
        rules[f"{s}WRB"] = ("wrist bar, pinky side (ulnar styloid)", lambda J, w=wri: J[jn(w)], DOWN, SKIN)
        rules[f"{s}WRI"] = ("wrist, dorsal, between the styloids", lambda J, w=wri: J[jn(w)], lat(s), SKIN)
        rules[f"{s}FIN"] = (
            "dorsum of the hand, head of the second metacarpal",
            lambda J, w=wri, e=elb: J[jn(w)] + 0.08 * (J[jn(w)] - J[jn(e)]) / np.linalg.norm(J[jn(w)] - J[jn(e)]),
            lat(s),
            SKIN,
        )
        rules[f"{s}ASI"] = ("anterior superior iliac spine", lambda J, h=hip, x=x: J[jn(h)] + np.array([0.01 * x, 0, 0.09]), FRONT, SKIN)
        rules[f"{s}PSI"] = ("posterior superior iliac spine", lambda J, h=hip: 0.5 * (J[jn(h)] + J[jn("pelvis")]) + np.array([0, 0, 0.07]), BACK, SKIN)
        rules[f"{s}THI"] = ("thigh, lateral, lower third", lerp(hip, knee, 0.65), lat(s), SKIN)
        rules[f"{s}KNE"] = ("lateral epicondyle of the femur", lambda J, k=knee: J[jn(k)], lat(s), SKIN)
        rules[f"{s}TIB"] = ("shank, lateral, lower third", lerp(knee, ankle, 0.65), lat(s), SKIN)
        rules[f"{s}ANK"] = ("lateral malleolus", lambda J, a=ankle: J[jn(a)], lat(s), SKIN)
        rules[f"{s}HEE"] = ("calcaneus, same height as the toe marker", lambda J, a=ankle, f=foot: np.array([J[jn(a)][0], J[jn(a)][1], J[jn(f)][2] + 0.01]), BACK, SKIN)
        rules[f"{s}TOE"] = ("dorsum of the foot, head of the second metatarsal", lambda J, f=foot: J[jn(f)], UP, SKIN)
        # Helen Hayes wands.
        rules[f"{s}THW"] = ("thigh wand, lateral, middle of the thigh", lerp(hip, knee, 0.5), lat(s), WAND)
        rules[f"{s}SHW"] = ("shank wand, lateral, middle of the shank", lerp(knee, ankle, 0.5), lat(s), WAND)
        # Biogesta simplified set.
        rules[f"{s}TRO"] = ("greater trochanter", lambda J, h=hip: J[jn(h)] + np.array([0, 0, 0.0]), lat(s), SKIN)
        rules[f"{s}MT5"] = ("head of the fifth metatarsal, lateral", lambda J, f=foot: J[jn(f)] + np.array([0, 0.02, -0.01]), lat(s), SKIN)
        rules[f"{s}SCA"] = ("scapula, lower angle", lambda J, c=col, x=x: J[jn(c)] + np.array([0.06 * x, 0, -0.13]), BACK, SKIN)
    return rules


def marker_sets():
    """name -> (description, [(label, rule)])."""
    def both(*names):
        return [(f"{s}{n}", f"{s}{n}") for n in names for s in ("L", "R")]

    q16 = [("HEAD", "HEAD"), ("C7", "C7"), ("STRN", "STRN"), ("SACR", "SACR")] + both("SHO", "WRI", "ASI", "KNE", "ANK", "TOE")
    pig = (
        both("FHD", "BHD")
        + [("C7", "C7"), ("T10", "T10"), ("CLAV", "CLAV"), ("STRN", "STRN"), ("RBAK", "RBAK")]
        + both("SHO", "UPA", "ELB", "FRM", "WRA", "WRB", "FIN")
        + both("ASI", "PSI", "THI", "KNE", "TIB", "ANK", "HEE", "TOE")
    )
    hh = [("THEA", "THEA"), ("FHEA", "FHEA"), ("RHEA", "RHEA"), ("ROFF", "ROFF"), ("VSAC", "VSAC")]
    hh += both("SHO", "ELB", "WRI", "ASI", "KNE", "ANK", "HEE")
    hh += [(f"{s}THI", f"{s}THW") for s in ("L", "R")] + [(f"{s}SHA", f"{s}SHW") for s in ("L", "R")]
    hh += [("L.TO", "LTOE"), ("R.TO", "RTOE")]
    # Biogesta Saga-3RT simplified whole body (French labels: D = droite/right, G = gauche/left).
    bio = [("SS", "SACR"), ("C7", "C7"), ("OG", "LSCA")]
    for s, fr in (("R", "D"), ("L", "G")):
        bio += [
            (f"P{fr}", f"{s}MT5"),  # pied (foot)
            (f"C{fr}", f"{s}ANK"),  # cheville (ankle)
            (f"J{fr}", f"{s}TIB"),  # jambe (shank)
            (f"G{fr}", f"{s}KNE"),  # genou (knee)
            (f"F{fr}", f"{s}THI"),  # fémur (thigh)
            (f"B{fr}", f"{s}TRO"),  # bassin (hip)
            (f"E{fr}", f"{s}SHO"),  # épaule (shoulder)
        ]
    return {
        "qualisys16": (
            "16 markers in the spirit of the seed paper's 16 hand-picked vertices, chosen from a Qualisys full-body "
            "set: head, C7, sternum, sacrum, and on both sides shoulder, wrist, ASIS, knee, ankle, toe",
            q16,
        ),
        "plugin_gait": ("Vicon Plug-in Gait full body (39 markers), labels as in Vicon Nexus", pig),
        "helen_hayes": (
            "Helen Hayes full body as exported by Motion Analysis Cortex (head THEA/FHEA/RHEA, offset ROFF, "
            "thigh and shank wands 7 cm off the skin)",
            hh,
        ),
        "biogesta17": (
            "Biogesta Saga-3RT simplified whole body (17 markers, French labels: P pied, C cheville, J jambe, "
            "G genou, F fémur, B bassin, E épaule; D right, G left; SS sacrum, C7, OG left scapula)",
            bio,
        ),
    }


def ray_hits(v, faces, origin, direction):
    """All intersections of a ray with the mesh (Moller-Trumbore over every triangle): (t, face, bary)."""
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(direction[None], e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin[None] - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    w = np.einsum("j,ij->i", direction, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)
    idx = np.nonzero(hit)[0]
    return [(t[i], i, np.array([1 - u[i] - w[i], u[i], w[i]])) for i in idx]


def place_markers(v, faces, J):
    rules = landmark_rules()
    placed = {}
    for key, (desc, origin_fn, direction, offset) in rules.items():
        o = origin_fn(J)
        start = o + direction * 0.6
        hits = ray_hits(v, faces, start, -direction)
        if not hits:
            raise RuntimeError(f"marker rule {key}: the ray misses the body")
        _, fi, bary = min(hits, key=lambda h: h[0])
        bary = np.clip(bary, 0.0, 1.0)
        bary = bary / bary.sum()
        placed[key] = (desc, [int(x) for x in faces[fi]], [float(x) for x in bary], float(offset))
    return placed


# ----------------------------------------------------------------------------------------------
# Picture of the marker sets
# ----------------------------------------------------------------------------------------------


def render(v, faces, markers, size=360):
    """Orthographic front / back / left-side views; painter's algorithm; markers as dots."""
    from PIL import Image, ImageDraw

    views = [("front", np.array([[1, 0, 0], [0, 0, 1]]), np.array([0, -1, 0])),
             ("back", np.array([[-1, 0, 0], [0, 0, 1]]), np.array([0, 1, 0])),
             ("side", np.array([[0, -1, 0], [0, 0, 1]]), np.array([1, 0, 0]))]
    lo, hi = v.min(0), v.max(0)
    scale = (size - 20) / (hi[2] - lo[2])
    panels = []
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True) + 1e-12
    for _, P, toward in views:
        img = Image.new("RGB", (int(size * 0.7), size), "white")
        d = ImageDraw.Draw(img)
        depth = (v @ toward)  # larger = closer to the viewer
        uv = (v @ P.T)
        cx = img.width / 2 - scale * 0.5 * (uv[:, 0].min() + uv[:, 0].max())
        to_px = lambda q: (cx + scale * q[0], size - 10 - scale * (q[1] - lo[2]))
        items = []
        for fi, f in enumerate(faces):
            if fn[fi] @ toward <= 0:
                continue
            items.append((depth[f].mean(), "f", fi))
        for label, (p, col) in markers.items():
            items.append((p @ toward + 0.004, "m", (label, p, col)))
        items.sort(key=lambda t: t[0])
        for _, kind, x in items:
            if kind == "f":
                f = faces[x]
                shade = int(90 + 150 * max(0.0, fn[x] @ toward))
                d.polygon([to_px(uv[i]) for i in f], fill=(shade, shade, shade))
            else:
                label, p, col = x
                q = to_px(p @ P.T)
                d.ellipse([q[0] - 3, q[1] - 3, q[0] + 3, q[1] + 3], fill=col, outline="black")
        panels.append(img)
    w = sum(p.width for p in panels)
    out = Image.new("RGB", (w, size), "white")
    x = 0
    for p in panels:
        out.paste(p, (x, 0))
        x += p.width
    return out


# ----------------------------------------------------------------------------------------------
# Main
# ----------------------------------------------------------------------------------------------


def write_model_card(out: Path, st: dict, args, explained, sets):
    m, ra, ru = st["mesh"], st["rest_adult"], st["rest_uniform"]
    set_lines = "\n".join(f"| `{n}` | {len(items)} | {desc} |" for n, (desc, items) in sets.items())
    text = f"""# complete4d body models (derived from Anny 0.6.2)

Generated by `tools/export_body_model.py` (seed {SEED}, {st['seconds']:.0f} s on a 2-core CPU); every number
below was measured by that run and is also in `export_stats.json`. Data derived from Anny (Apache-2.0) and
MakeHuman/MPFB2 assets (CC0): see `ATTRIBUTION` and the two licence files.

## Conventions

Metres; Z up; the subject faces −Y; +X is the subject's left. 22 joints in SMPL order and with SMPL's
parent tree (`pelvis, left_hip, right_hip, spine1, left_knee, right_knee, spine2, left_ankle, right_ankle,
spine3, left_foot, right_foot, neck, left_collar, right_collar, head, left_shoulder, right_shoulder,
left_elbow, right_elbow, left_wrist, right_wrist`). The rest pose is MakeHuman's A-pose (arms about 48°
below horizontal, elbows flexed, forearms forward), not SMPL's T-pose. Local joint rotations `L_j` are
expressed in the rest-pose world axes:

```
v_shaped = v_template + shapedirs·β          J = j_template + j_shapedirs·β
G_0 = L_0, t_0 = J_0 + transl                G_j = G_parent(j) L_j, t_j = t_parent + G_parent (J_j − J_parent)
A_j = [G_j | t_j − G_j J_j]                   v = Σ_k w_k A_(i_k) [v_shaped; 1]   (4 influences per vertex)
```

Anny's 104 bones are folded into the 22 joints (each bone into its nearest kept ancestor, the five toe
chains into `left_foot`/`right_foot`, whose head is the mean of the five `toeN-1` heads). With all folded
bones at rest this is exact: the same LBS driven through Anny's own `world-orient` pose parameters
(`D_b = G_fold(b) R_b(β)`) reproduces Anny to {st['posed_exact_dense_toes_rest_max_mm']:.1e} mm.

## Mesh

`notoes` topology (single watertight component) remeshed isotropically (pymeshlab, target edge
{1000*args.target_len:.2f} mm, 10 iterations) and re-rigged by Anny's own barycentric retopology:
**{m['vertices']} vertices, {m['faces']} triangles, watertight, Euler characteristic {m['euler']}** (genus 0); edge
length median {m['edge_mm_median']:.1f} mm [p5 {m['edge_mm_p5']:.1f}, p95 {m['edge_mm_p95']:.1f}].

## Fitting model (`fitting.safetensors`, `fitting.json`)

- 8-dim PCA shape space, β ~ N(0, I) on the **adult prior**: ages 18–90 (Anny's `SimpleShapeDistribution`,
  heights/weights/muscle/proportions calibrated on WHO data), gender uniform in [0, 1]; {args.train} samples,
  PCA done exactly in Anny's {len(explained)}-dim compact blendshape space with uniform per-vertex weighting. The
  first 8 components explain {100*st['pca_explained_8']:.2f} % of the variance. Why adults: studio captures are
  of adults; a PCA fitted on Anny's whole phenotype cube spends its components on children and babies
  (the uniform prior's first component alone is overall size) and is worse on adults.
- Rest joints linear in β (least squares on the training bodies; they are exactly linear in Anny's
  coefficients, so their error is the PCA truncation's).
- Top-4 skin weights (renormalised); {st['skin_more_than_4']} vertices had more than 4 folded influences; the
  truncation drops at most {st['skin_top4_max_dropped_pct']:.1f} % of a vertex's weight.
- Exact phenotype → β map: `β = w(phenotype) · phenotype_to_beta − beta_offset`, where `w` are Anny's 624
  phenotype blend weights (products of piecewise-linear anchor weights, rows in `phenotype_rows`, anchors in
  `anchors_*`); a numpy port of `w` matches Anny to {st['phenotype_port_max_err']:.1e} and the map matches the PCA
  projection to {st['phenotype_map_max_err']:.1e}.

| error of the fitting model vs Anny | mean | max |
|---|---|---|
| rest vertices, {args.heldout} held-out adults | {ra['mean_mm']:.2f} mm | {ra['max_mm']:.1f} mm (95th pct of per-body max {ra['p95_body_max_mm']:.1f} mm) |
| rest joints, held-out adults | {ra['joints_mean_mm']:.2f} mm | {ra['joints_max_mm']:.1f} mm |
| rest vertices, {args.heldout} bodies uniform on the phenotype cube (children included, outside the prior) | {ru['mean_mm']:.1f} mm | {ru['max_mm']:.0f} mm |
| posed vertices, reference set adults (PCA-8 β from the phenotype map, walking-like poses, toe flexion) | {st['posed_fit_adult_mean_mm']:.2f} mm | {st['posed_fit_adult_max_mm']:.1f} mm |
| posed vertices, exact shape, dense weights, toe flexion (the merged toe joint alone) | {st['posed_exact_dense_mean_mm']:.3f} mm | {st['posed_exact_dense_max_mm']:.2f} mm |
| posed vertices, exact shape, top-4 weights, toe flexion | {st['posed_top4_mean_mm']:.3f} mm | {st['posed_top4_max_mm']:.2f} mm |

## Truth model (`truth.safetensors`, `truth.json`)

Anny's exact 6-phenotype shape model on the same mesh — the simulator draws bodies from it, so benchmarks
are not limited to the space the fit searches: `v = v_template + c · blendshapes`, `J = j_template +
c · j_blendshapes`, `c = w(phenotype) · projection`; dense folded skin weights (`skin_weights_dense`). The
{len(explained)} blendshapes are stored in float16: {st['truth_f16_mean_mm']:.4f} mm mean, {st['truth_f16_max_mm']:.3f} mm max
error on 100 held-out adults ({st['truth_f16_uniform_mean_mm']:.4f} mm mean, {st['truth_f16_uniform_max_mm']:.3f} mm max on 100 bodies
uniform on the phenotype cube, whose larger coefficients amplify the rounding).

## Reference (`reference.safetensors`)

{args.reference} cases ({args.reference - args.reference // 4} adults from the prior, {args.reference // 4} uniform on the phenotype cube), each with
a walking-like random pose (every joint a random axis and 30–100 % of a per-joint maximum: pelvis 20°,
hips 40°, knees 60°, ankles 20°, toes 20° flexion, spine 10°, neck/head 15°, collars 10°, shoulders 35°,
elbows 60°, wrists 25°) and a random translation: Anny's own rest and posed vertices, our rest joints and
posed joints, the phenotypes and their β. It is the oracle of the Rust tests.

## Marker sets (`markers/*.toml`, picture `markers.png`)

| set | markers | what |
|---|---|---|
{set_lines}

Each marker is a surface point (a triangle's three vertices and barycentric weights) plus an offset along
the surface normal: 9.5 mm for skin markers (14 mm marker: 7 mm radius + 2.5 mm base), 15 mm for headband
markers, 70 mm for Helen Hayes wands. Placement: each landmark is defined on the mean-shape rest mesh by an
origin computed from the rest joints (a joint, a point between two joints, or a joint plus a small offset)
and a body direction (left/right = lateral, front = −Y, back = +Y, up, down); the marker sits where a ray
coming from outside along that direction first meets the skin. The rule of each landmark is written in
the `landmark` field of its marker and in `landmark_rules()` of the exporter; `markers.png` shows front,
back and side views of every set on the rest mesh.
"""
    (out / "MODEL_CARD.md").write_text(text)


def save_safetensors(path: Path, arrays: dict):
    from safetensors.numpy import save_file

    save_file({k: np.ascontiguousarray(a) for k, a in arrays.items()}, str(path))


def write_marker_sets(out, v_mean, faces, J_template, vn):
    """Places every marker set on the mean-shape rest mesh; writes markers/*.toml and markers.png
    (`vn`: vertex normals, for the picture)."""
    placed = place_markers(v_mean, faces, J_template)
    sets = marker_sets()
    colors = {"qualisys16": (220, 40, 40), "plugin_gait": (30, 110, 220), "helen_hayes": (20, 160, 60), "biogesta17": (200, 120, 0)}
    panels = []
    for name, (desc, items) in sets.items():
        lines = [
            f"# Marker set `{name}`: {desc}.",
            "# Generated by tools/export_body_model.py from anatomical rules on the mean-shape rest mesh:",
            "# each marker is a surface point (triangle vertices + barycentric weights) moved `offset_m` along",
            "# the surface normal (marker radius + base, or a wand). Edit or add sets in the same format.",
            f'name = "{name}"',
            f'description = "{desc}"',
            "",
        ]
        pts = {}
        for label, rule in items:
            rdesc, f, bary, off = placed[rule]
            lines += [
                "[[marker]]",
                f'label = "{label}"',
                f'landmark = "{rdesc}"',
                f"vertices = [{f[0]}, {f[1]}, {f[2]}]",
                f"weights = [{bary[0]:.6f}, {bary[1]:.6f}, {bary[2]:.6f}]",
                f"offset_m = {off}",
                "",
            ]
            p = sum(w * v_mean[i] for i, w in zip(f, bary))
            n = sum(w * vn[i] for i, w in zip(f, bary))
            n = n / np.linalg.norm(n)
            pts[label] = (p + off * n, colors[name])
        (out / "markers" / f"{name}.toml").write_text("\n".join(lines))
        panels.append((name, render(v_mean, faces, pts)))
    from PIL import Image, ImageDraw

    W_img = panels[0][1].width
    pic = Image.new("RGB", (W_img, sum(p.height + 22 for _, p in panels)), "white")
    y = 0
    dr = ImageDraw.Draw(pic)
    for name, p in panels:
        dr.text((8, y + 4), f"{name} ({len(sets[name][1])} markers): front, back, left side", fill="black")
        pic.paste(p, (0, y + 22))
        y += p.height + 22
    pic.save(out / "markers.png")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "models" / "body")
    ap.add_argument("--train", type=int, default=5000, help="phenotype samples for the PCA")
    ap.add_argument("--heldout", type=int, default=500, help="held-out phenotype samples for the errors")
    ap.add_argument("--reference", type=int, default=20, help="phenotype/pose cases in the Rust oracle")
    ap.add_argument("--target-len", type=float, default=0.01826, help="remeshing edge length (m)")
    ap.add_argument("--markers-only", action="store_true",
                    help="only re-place the marker sets (markers/*.toml, markers.png) on the shipped fitting model in --out")
    args = ap.parse_args()
    if args.markers_only:
        import trimesh
        from safetensors.numpy import load_file

        fit = load_file(str(args.out / "fitting.safetensors"))
        v_mean, faces, J_template = fit["v_template"].astype(np.float64), fit["faces"], fit["j_template"].astype(np.float64)
        tm = trimesh.Trimesh(v_mean, faces, process=False)
        write_marker_sets(args.out, v_mean, faces, J_template, tm.vertex_normals)
        return
    out: Path = args.out
    (out / "markers").mkdir(parents=True, exist_ok=True)
    torch.manual_seed(SEED)
    rng = np.random.default_rng(SEED)
    t_start = time.time()

    log("building the remeshed Anny model")
    anny, model = build_models(args.target_len)
    V = model.template_vertices.shape[0]
    faces = np.asarray(model.faces.cpu().numpy(), dtype=np.int64)
    if faces.shape[1] != 3:
        raise RuntimeError("expected a triangle mesh")
    import trimesh

    tm = trimesh.Trimesh(vertices=model.template_vertices.numpy(), faces=faces, process=False)
    watertight = bool(tm.is_watertight)
    euler = int(tm.euler_number)
    edges = tm.edges_unique_length
    log(f"mesh: {V} vertices, {len(faces)} triangles, watertight={watertight}, euler={euler}, "
        f"edge median {1000*np.median(edges):.1f} mm [p5 {1000*np.percentile(edges,5):.1f}, p95 {1000*np.percentile(edges,95):.1f}]")
    fold, toe_heads = joint_fold(model)
    nb = len(model.bone_labels)
    if list(model.phenotype_labels) != PHENOTYPES:
        raise RuntimeError(f"unexpected phenotype labels {model.phenotype_labels}")

    # Shape-space samples: adult prior (18-90 years, WHO-calibrated heights) for the PCA.
    from anny.shape_distribution import SimpleShapeDistribution

    dist = SimpleShapeDistribution(
        model,
        morphological_age_distribution=torch.distributions.Uniform(
            torch.tensor(18.0, dtype=torch.float64), torch.tensor(90.0, dtype=torch.float64)
        ),
    )

    def sample_adult(n):
        _, s = dist.sample(n)
        return torch.stack([s[k] for k in PHENOTYPES], dim=1).to(torch.float64)

    ph_train = sample_adult(args.train)
    ph_test = sample_adult(args.heldout)
    ph_uniform = torch.rand((args.heldout, 6), dtype=torch.float64)
    with torch.no_grad():
        c_train = coefficients(model, ph_train).numpy()
        c_test = coefficients(model, ph_test).numpy()
        c_unif = coefficients(model, ph_uniform).numpy()
    BS = model.blendshapes.numpy().reshape(model.blendshapes.shape[0], -1)  # (136, 3V)
    T = model.template_vertices.numpy().reshape(-1)
    HB = model.bone_heads_blendshapes.numpy()  # (136, 104, 3)
    H0 = model.template_bone_heads.numpy()  # (104, 3)
    K = BS.shape[0]
    log(f"{K} compact phenotype blendshapes")

    # Exact PCA in coefficient space with uniform per-vertex weighting.
    Q, Rr = np.linalg.qr(BS.T)  # BS.T = Q Rr, Q (3V, K)
    mu = c_train.mean(0)
    Y = (c_train - mu) @ Rr.T  # (N, K) = coordinates of the centred shapes in Q
    cov = Y.T @ Y / (len(Y) - 1)
    lam, U = np.linalg.eigh(cov)
    order = np.argsort(lam)[::-1]
    lam, U = lam[order], U[:, order]
    explained = lam / lam.sum()
    n_beta = 8
    U8, s8 = U[:, :n_beta], np.sqrt(lam[:n_beta])
    M = (U8 / s8).T @ Rr  # beta = M (c - mu)
    shapedirs = (Q @ (U8 * s8)).reshape(V, 3, n_beta)
    v_mean = (T + mu @ BS).reshape(V, 3)

    def betas_of(c):
        return (c - mu) @ M.T

    def pca_verts(beta):
        return v_mean[None] + np.einsum("vdk,nk->nvd", shapedirs, beta)

    def exact_verts(c):
        return (T[None] + c @ BS).reshape(-1, V, 3)

    # Joints: exactly linear in c; least-squares linear in beta on the training set.
    J_of_c = lambda c: joints_from_heads((H0[None] + np.einsum("nk,kbd->nbd", c, HB)), model, toe_heads)
    Jtr = J_of_c(c_train).reshape(len(c_train), -1)
    btr = betas_of(c_train)
    Xd = np.concatenate([np.ones((len(btr), 1)), btr], axis=1)
    coef, *_ = np.linalg.lstsq(Xd, Jtr, rcond=None)
    J_template = coef[0].reshape(22, 3)
    J_shapedirs = coef[1:].T.reshape(22, 3, n_beta)

    # Skin weights folded into the 22 joints; top-4.
    vw = model.vertex_bone_weights.numpy()
    vi = model.vertex_bone_indices.numpy()
    dense104 = np.zeros((V, nb))
    np.add.at(dense104, (np.repeat(np.arange(V), vi.shape[1]), vi.reshape(-1)), vw.reshape(-1))
    dense104 /= dense104.sum(1, keepdims=True)
    W22 = np.zeros((V, 22))
    for b in range(nb):
        W22[:, fold[b]] += dense104[:, b]
    top = np.argsort(-W22, axis=1)[:, :4]
    tw = np.take_along_axis(W22, top, axis=1)
    dropped_mass = 1.0 - tw.sum(1)
    tw = tw / tw.sum(1, keepdims=True)
    W4 = np.zeros_like(W22)
    np.put_along_axis(W4, top, tw, axis=1)
    influences = (W22 > 1e-8).sum(1)
    log(f"skin: >4 influences on {(influences > 4).sum()} vertices; top-4 drops at most {100*dropped_mass.max():.1f} % of a vertex's weight")

    # Phenotype -> beta map: beta = w(ph) @ P M^T - mu M^T with w the 624 phenotype blend weights.
    P = model.phenotype_blendshape_projection.numpy()  # (624, K)
    mask = model.stacked_phenotype_blend_shapes_mask.numpy()  # (624, 26)
    rows = -np.ones((mask.shape[0], 6), dtype=np.int16)
    for k in range(mask.shape[0]):
        idx = np.nonzero(mask[k] > 0.5)[0]
        if len(idx) > 6:
            raise RuntimeError("a phenotype blendshape with more than 6 factors")
        rows[k, : len(idx)] = idx
    anchors = {f: model.anchors[f].numpy() for f, _ in VARIATIONS if f != "race"}
    phen_to_beta = P @ M.T
    beta_offset = mu @ M.T

    def np_blend_weights(ph):
        """numpy port of anny's phenotype_blendshape_weights (the Rust side does the same)."""
        ph = np.asarray(ph, dtype=np.float64)
        cols = []
        for f, keys in VARIATIONS:
            if f == "race":
                cols.append(np.full((len(ph), 3), 1.0 / 3.0))
                continue
            val = ph[:, PHENOTYPES.index(f)] if f in PHENOTYPES else np.full(len(ph), 0.5)
            a = anchors[f]
            val = np.clip(val, a[0], a[-1])
            idx = np.clip(np.searchsorted(a, val, side="left"), 1, len(a) - 1)
            alpha = (val - a[idx - 1]) / (a[idx] - a[idx - 1])
            w = np.zeros((len(ph), len(a)))
            w[np.arange(len(ph)), idx - 1] = 1 - alpha
            w[np.arange(len(ph)), idx] = alpha
            cols.append(w)
        phens = np.concatenate(cols, axis=1)
        out = np.ones((len(ph), rows.shape[0]))
        for k in range(rows.shape[0]):
            for r in rows[k]:
                if r >= 0:
                    out[:, k] *= phens[:, r]
        return out

    with torch.no_grad():
        w_torch = blend_weights(anny, model, ph_test[:50]).numpy()
    w_np = np_blend_weights(ph_test[:50].numpy())
    port_err = np.abs(w_np - w_torch).max()
    log(f"numpy port of the phenotype blend weights: max error {port_err:.2e}")
    if port_err > 1e-9:
        raise RuntimeError("phenotype blend-weight port disagrees with anny")
    map_err = np.abs(np_blend_weights(ph_test.numpy()) @ phen_to_beta - beta_offset - betas_of(c_test)).max()
    log(f"phenotype -> beta map vs projection: max error {map_err:.2e}")

    # Rest-shape errors of the fitting model on held-out bodies.
    def rest_errors(c):
        ex = exact_verts(c)
        pc = pca_verts(betas_of(c))
        e = np.linalg.norm(ex - pc, axis=-1) * 1000
        Jex = J_of_c(c)
        Jpc = J_template[None] + np.einsum("jdk,nk->njd", J_shapedirs, betas_of(c))
        ej = np.linalg.norm(Jex - Jpc, axis=-1) * 1000
        return e, ej

    e_adult, ej_adult = rest_errors(c_test)
    e_unif, ej_unif = rest_errors(c_unif)
    log(f"PCA-8 rest vertices, adult held-out: mean {e_adult.mean():.2f} mm, max {e_adult.max():.1f} mm; joints mean {ej_adult.mean():.2f} max {ej_adult.max():.1f}")

    # Truth model: exact phenotype model on the same mesh, float16 blendshapes.
    BS16 = model.blendshapes.numpy().astype(np.float16)
    J_blend = joints_from_heads(HB, model, toe_heads)  # (K, 22, 3) (linear: the toe mean commutes)
    J0 = joints_from_heads(H0[None], model, toe_heads)[0]
    def f16_err(c):
        ex16 = (T[None] + c @ BS16.astype(np.float64).reshape(K, -1)).reshape(-1, V, 3)
        return np.linalg.norm(exact_verts(c) - ex16, axis=-1) * 1000

    e16 = f16_err(c_test[:100])
    e16u = f16_err(c_unif[:100])
    log(f"truth model float16 blendshapes: adults mean {e16.mean():.4f} mm, max {e16.max():.3f} mm; uniform max {e16u.max():.3f} mm")

    # Oracle: Anny's own posed vertices for random phenotypes (mostly adults, some uniform) and poses.
    n_ref = args.reference
    ph_ref = torch.cat([sample_adult(n_ref - n_ref // 4), torch.rand((n_ref // 4, 6), dtype=torch.float64)])
    Ls, ts = zip(*[random_pose(rng) for _ in range(n_ref)])
    Ls, ts = np.stack(Ls), np.stack(ts)
    with torch.no_grad():
        ref_v, ref_bones, rest_out = anny_posed(model, ph_ref, Ls, ts, fold)
        c_ref = coefficients(model, ph_ref).numpy()
    ref_rest_v = rest_out["rest_vertices"].numpy()
    ref_J_rest = joints_from_heads(rest_out["rest_bone_heads"].numpy(), model, toe_heads)
    ref_J_posed = np.stack([fk(Ls[i : i + 1], ref_J_rest[i], ts[i : i + 1])[2][0] for i in range(n_ref)])
    # Self-check: with the toes at rest (the merged toe joint is the rig's only approximation), the
    # exact rest shape and joints with the dense folded weights reproduce anny.
    Ls0 = Ls.copy()
    Ls0[:, 10] = np.eye(3)
    Ls0[:, 11] = np.eye(3)
    with torch.no_grad():
        ref_v0, _, _ = anny_posed(model, ph_ref, Ls0, ts, fold)
    err_exact = np.stack([
        np.linalg.norm(lbs(Ls0[i : i + 1], ref_J_rest[i], ts[i : i + 1], ref_rest_v[i], W22)[0][0] - ref_v0[i], axis=-1)
        for i in range(n_ref)
    ]) * 1000
    # Then with toe flexion: exact shape + dense / top-4 weights, and the full fitting model.
    err_dense, err_top4, err_fit = [], [], []
    beta_ref = np_blend_weights(ph_ref.numpy()) @ phen_to_beta - beta_offset
    for i in range(n_ref):
        v_ex, _ = lbs(Ls[i : i + 1], ref_J_rest[i], ts[i : i + 1], ref_rest_v[i], W22)
        err_dense.append(np.linalg.norm(v_ex[0] - ref_v[i], axis=-1))
        v_t4, _ = lbs(Ls[i : i + 1], ref_J_rest[i], ts[i : i + 1], ref_rest_v[i], W4)
        err_top4.append(np.linalg.norm(v_t4[0] - ref_v[i], axis=-1))
        vb = pca_verts(beta_ref[i : i + 1])[0]
        Jb = J_template + J_shapedirs @ beta_ref[i]
        v_fit, _ = lbs(Ls[i : i + 1], Jb, ts[i : i + 1], vb, W4)
        err_fit.append(np.linalg.norm(v_fit[0] - ref_v[i], axis=-1))
    err_dense, err_top4, err_fit = (np.stack(e) * 1000 for e in (err_dense, err_top4, err_fit))
    adult = slice(0, n_ref - n_ref // 4)
    log(f"vs anny posed: toes at rest, exact+dense max {err_exact.max():.5f} mm; with toe flexion exact+dense max {err_dense.max():.2f} mm, exact+top4 max {err_top4.max():.2f} mean {err_top4.mean():.3f}; "
        f"fitting model adults max {err_fit[adult].max():.1f} mean {err_fit[adult].mean():.2f}, all max {err_fit.max():.1f} mean {err_fit.mean():.2f}")
    if err_exact.max() > 0.01:
        raise RuntimeError("the reduced 22-joint LBS does not reproduce anny: check the pose conversion")

    # Markers on the mean shape at rest.
    write_marker_sets(out, v_mean, faces, J_template, tm.vertex_normals)

    # Files.
    joint_names = [n for n, _ in JOINTS]
    save_safetensors(out / "fitting.safetensors", {
        "v_template": v_mean.astype(np.float32),
        "faces": faces.astype(np.int32),
        "shapedirs": shapedirs.astype(np.float32),
        "j_template": J_template.astype(np.float32),
        "j_shapedirs": J_shapedirs.astype(np.float32),
        "parents": np.array(SMPL_PARENTS, dtype=np.int32),
        "skin_indices": top.astype(np.int32),
        "skin_weights": tw.astype(np.float32),
        "phenotype_rows": rows.astype(np.int32),
        "phenotype_to_beta": phen_to_beta.astype(np.float32),
        "beta_offset": beta_offset.astype(np.float32),
        **{f"anchors_{f}": a.astype(np.float32) for f, a in anchors.items()},
    })
    meta_common = {
        "units": "metres", "axes": "Z up, subject faces -Y, +X is the subject's left",
        "joint_names": joint_names, "parents": SMPL_PARENTS,
        "phenotype_labels": PHENOTYPES,
        "variations": [[f, keys] for f, keys in VARIATIONS],
        "source": "anny 0.6.2 (NAVER LABS), topology notoes remeshed isotropically",
    }
    (out / "fitting.json").write_text(json.dumps({
        **meta_common,
        "model": "fitting",
        "num_vertices": V, "num_faces": int(len(faces)), "num_betas": n_beta,
        "prior": "adults 18-90 years (anny SimpleShapeDistribution, WHO-calibrated height), uniform gender",
        "pca_train_samples": args.train,
        "explained_variance_ratio": [float(x) for x in explained[:16]],
        "beta_is_standard_normal_on_prior": True,
        "seed": SEED,
    }, indent=1))
    save_safetensors(out / "truth.safetensors", {
        "v_template": T.reshape(V, 3).astype(np.float32),
        "blendshapes": BS16.reshape(K, V, 3),
        "j_template": J0.astype(np.float32),
        "j_blendshapes": J_blend.astype(np.float32),
        "projection": P.astype(np.float32),
        "phenotype_rows": rows.astype(np.int32),
        "skin_weights_dense": W22.astype(np.float32),
        **{f"anchors_{f}": a.astype(np.float32) for f, a in anchors.items()},
    })
    (out / "truth.json").write_text(json.dumps({**meta_common, "model": "truth", "num_vertices": V, "num_blendshapes": K,
        "blendshape_dtype": "float16", "seed": SEED}, indent=1))
    save_safetensors(out / "reference.safetensors", {
        "phenotypes": ph_ref.numpy().astype(np.float32),
        "betas": beta_ref.astype(np.float32),
        "local_rotations": Ls.astype(np.float32),
        "translations": ts.astype(np.float32),
        "rest_vertices": ref_rest_v.astype(np.float32),
        "rest_joints": ref_J_rest.astype(np.float32),
        "posed_vertices": ref_v.astype(np.float32),
        "posed_joints": ref_J_posed.astype(np.float32),
    })

    # Licences and attribution.
    import anny as anny_pkg

    pkg = Path(anny_pkg.__file__).parent
    lic = next(pkg.parent.glob("anny-0.6.2.dist-info/licenses/LICENSE"))
    shutil.copy(lic, out / "LICENSE-anny-Apache-2.0.txt")
    shutil.copy(pkg / "data" / "mpfb2" / "LICENSE.md", out / "LICENSE-MPFB2-assets-CC0-1.0.md")
    (out / "ATTRIBUTION").write_text(
        "This body model data is derived from Anny 0.6.2 (https://github.com/naver/anny), Copyright (C) 2025 NAVER\n"
        "Corporation, licensed under the Apache License, Version 2.0 (see LICENSE-anny-Apache-2.0.txt). It was modified:\n"
        "re-meshed, reduced to 22 joints, shape space re-fitted by PCA, skin weights folded and truncated, marker sets\n"
        "added. Anny builds on MakeHuman assets adapted from MPFB2 (https://github.com/makehumancommunity/mpfb2), dedicated\n"
        "to the public domain under CC0 1.0 (see LICENSE-MPFB2-assets-CC0-1.0.md). Please cite: R. Bregier et al.,\n"
        "\"Human Mesh Modeling for Anny Body\", ECCV 2026.\n"
    )
    stats = {
        "mesh": {"vertices": V, "faces": int(len(faces)), "watertight": watertight, "euler": euler,
                 "edge_mm_median": 1000 * float(np.median(edges)), "edge_mm_p5": 1000 * float(np.percentile(edges, 5)),
                 "edge_mm_p95": 1000 * float(np.percentile(edges, 95))},
        "pca_explained_8": float(explained[:8].sum()),
        "rest_adult": {"mean_mm": float(e_adult.mean()), "max_mm": float(e_adult.max()),
                       "p95_body_max_mm": float(np.percentile(e_adult.max(1), 95)),
                       "joints_mean_mm": float(ej_adult.mean()), "joints_max_mm": float(ej_adult.max())},
        "rest_uniform": {"mean_mm": float(e_unif.mean()), "max_mm": float(e_unif.max()),
                         "joints_mean_mm": float(ej_unif.mean()), "joints_max_mm": float(ej_unif.max())},
        "posed_exact_dense_toes_rest_max_mm": float(err_exact.max()),
        "posed_exact_dense_max_mm": float(err_dense.max()), "posed_exact_dense_mean_mm": float(err_dense.mean()),
        "posed_top4_max_mm": float(err_top4.max()), "posed_top4_mean_mm": float(err_top4.mean()),
        "posed_fit_adult_max_mm": float(err_fit[adult].max()), "posed_fit_adult_mean_mm": float(err_fit[adult].mean()),
        "posed_fit_all_max_mm": float(err_fit.max()), "posed_fit_all_mean_mm": float(err_fit.mean()),
        "truth_f16_max_mm": float(e16.max()), "truth_f16_mean_mm": float(e16.mean()),
        "truth_f16_uniform_max_mm": float(e16u.max()), "truth_f16_uniform_mean_mm": float(e16u.mean()),
        "skin_more_than_4": int((influences > 4).sum()), "skin_top4_max_dropped_pct": 100 * float(dropped_mass.max()),
        "phenotype_port_max_err": float(port_err), "phenotype_map_max_err": float(map_err),
        "seconds": time.time() - t_start,
    }
    (out / "export_stats.json").write_text(json.dumps(stats, indent=1))
    write_model_card(out, stats, args, explained, sets)
    sums = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(out.glob("*.safetensors"))}
    (out / "SHA256SUMS").write_text("".join(f"{h}  {n}\n" for n, h in sums.items()))
    log(f"done in {time.time() - t_start:.0f} s: {json.dumps(stats)}")


if __name__ == "__main__":
    sys.exit(main())
