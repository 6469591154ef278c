//! Writes the mannequin as a binary glTF 2.0 (`.glb`): the skeleton as
//! nodes, a rigidly skinned box-per-bone body (vertex colours), and the
//! clips as animations. Written by hand (the format is small): JSON chunk,
//! binary chunk, nothing else.

use bevy::math::{Mat4, Vec3};
use std::fmt::Write;

use super::{Bone, ClipSamples, MannequinSpec};

/// Bytes of a `.glb` holding the mannequin `spec` and `clips`.
///
/// ```
/// # use bevy_ik_rig::mannequin::{MannequinSpec, write_glb};
/// let spec = MannequinSpec::standard();
/// let glb = write_glb(&spec, &[spec.sample_walk(24)]);
/// assert_eq!(&glb[0..4], b"glTF");
/// ```
pub fn write_glb(spec: &MannequinSpec, clips: &[ClipSamples]) -> Vec<u8> {
    let mut out = GltfBuilder::default();
    let rest_world = rest_world_positions(spec);

    // Nodes: 0 the root, 1..=21 the bones, 22 the skinned mesh, 23 the
    // armature if there is one.
    let bone_node = |bone: Bone| 1 + bone.index();
    let mesh_node = 1 + Bone::ALL.len();
    let armature_node = mesh_node + 1;
    let top = if spec.armature_name().is_some() {
        armature_node
    } else {
        bone_node(Bone::Hips)
    };
    let mut nodes = Vec::new();
    nodes.push(format!(
        r#"{{"name":{},"children":[{},{}]}}"#,
        json_string(&spec.name),
        top,
        mesh_node
    ));
    for bone in Bone::ALL {
        let children: Vec<String> = Bone::ALL
            .iter()
            .filter(|child| child.parent() == Some(bone))
            .map(|child| bone_node(*child).to_string())
            .collect();
        let (t, r) = spec.in_armature(bone, spec.rest_offset(bone), bevy::math::Quat::IDENTITY);
        let mut node = format!(
            r#"{{"name":{},"translation":[{},{},{}]"#,
            json_string(spec.naming.name(bone)),
            t.x,
            t.y,
            t.z
        );
        if r != bevy::math::Quat::IDENTITY {
            let _ = write!(node, r#","rotation":[{},{},{},{}]"#, r.x, r.y, r.z, r.w);
        }
        if !children.is_empty() {
            let _ = write!(node, r#","children":[{}]"#, children.join(","));
        }
        node.push('}');
        nodes.push(node);
    }
    nodes.push(r#"{"name":"body","mesh":0,"skin":0}"#.to_string());
    if let Some(name) = spec.armature_name() {
        let a = &spec.armature;
        let (t, r, s) = (a.translation, a.rotation, a.scale);
        nodes.push(format!(
            r#"{{"name":{},"translation":[{},{},{}],"rotation":[{},{},{},{}],"scale":[{},{},{}],"children":[{}]}}"#,
            json_string(name),
            t.x, t.y, t.z, r.x, r.y, r.z, r.w, s.x, s.y, s.z,
            bone_node(Bone::Hips)
        ));
    }

    // The body: boxes skinned to their bones.
    let body = body_mesh(spec, &rest_world);
    let positions = out.accessor_vec3(&body.positions, true);
    let normals = out.accessor_vec3(&body.normals, false);
    let colors = out.accessor_vec3(&body.colors, false);
    let joints = out.accessor_joints(&body.joints);
    let weights = out.accessor_weights(body.joints.len());
    let indices = out.accessor_indices(&body.indices);
    let inverse_binds: Vec<Mat4> = Bone::ALL
        .iter()
        .map(|bone| Mat4::from_translation(rest_world[bone.index()]).inverse())
        .collect();
    let inverse_binds = out.accessor_mat4(&inverse_binds);

    let mut animations = Vec::new();
    for clip in clips {
        let input = out.accessor_times(&clip.times);
        let mut samplers = Vec::new();
        let mut channels = Vec::new();
        for bone in Bone::ALL {
            let keys = &clip.keys[bone.index()];
            let rotations: Vec<[f32; 4]> = keys
                .iter()
                .map(|k| {
                    spec.in_armature(bone, k.translation, k.rotation)
                        .1
                        .to_array()
                })
                .collect();
            let output = out.accessor_vec4(&rotations);
            channels.push(format!(
                r#"{{"sampler":{},"target":{{"node":{},"path":"rotation"}}}}"#,
                samplers.len(),
                bone_node(bone)
            ));
            samplers.push(format!(
                r#"{{"input":{input},"output":{output},"interpolation":"LINEAR"}}"#
            ));
            if bone == Bone::Hips {
                let translations: Vec<Vec3> = keys
                    .iter()
                    .map(|k| spec.in_armature(bone, k.translation, k.rotation).0)
                    .collect();
                let output = out.accessor_vec3(&translations, false);
                channels.push(format!(
                    r#"{{"sampler":{},"target":{{"node":{},"path":"translation"}}}}"#,
                    samplers.len(),
                    bone_node(bone)
                ));
                samplers.push(format!(
                    r#"{{"input":{input},"output":{output},"interpolation":"LINEAR"}}"#
                ));
            }
        }
        animations.push(format!(
            r#"{{"name":{},"channels":[{}],"samplers":[{}]}}"#,
            json_string(&clip.name),
            channels.join(","),
            samplers.join(",")
        ));
    }

    let joint_nodes: Vec<String> = Bone::ALL
        .iter()
        .map(|b| bone_node(*b).to_string())
        .collect();
    let json = format!(
        concat!(
            r#"{{"asset":{{"version":"2.0","generator":"bevy_ik_rig mannequin"}},"#,
            r#""scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{nodes}],"#,
            r#""skins":[{{"joints":[{joints}],"inverseBindMatrices":{ibm},"skeleton":{hips}}}],"#,
            r#""meshes":[{{"name":"body","primitives":[{{"attributes":{{"POSITION":{pos},"NORMAL":{nrm},"COLOR_0":{col},"JOINTS_0":{jnt},"WEIGHTS_0":{wgt}}},"indices":{idx},"material":0}}]}}],"#,
            r#""materials":[{{"name":"skin","pbrMetallicRoughness":{{"baseColorFactor":[1,1,1,1],"metallicFactor":0,"roughnessFactor":0.65}}}}],"#,
            r#""animations":[{anims}],"#,
            r#""buffers":[{{"byteLength":{len}}}],"bufferViews":[{views}],"accessors":[{accessors}]}}"#
        ),
        nodes = nodes.join(","),
        joints = joint_nodes.join(","),
        ibm = inverse_binds,
        hips = bone_node(Bone::Hips),
        pos = positions,
        nrm = normals,
        col = colors,
        jnt = joints,
        wgt = weights,
        idx = indices,
        anims = animations.join(","),
        len = out.bin.len(),
        views = out.views.join(","),
        accessors = out.accessors.join(","),
    );
    glb_container(json.into_bytes(), out.bin)
}

/// Rest world position of every bone (the root at the origin; all rest
/// rotations are the identity, so offsets simply add up).
fn rest_world_positions(spec: &MannequinSpec) -> Vec<Vec3> {
    let mut world = vec![Vec3::ZERO; Bone::ALL.len()];
    for bone in Bone::ALL {
        let parent = bone.parent().map_or(Vec3::ZERO, |p| world[p.index()]);
        world[bone.index()] = parent + spec.rest_offset(bone);
    }
    world
}

#[derive(Default)]
struct BodyMesh {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    colors: Vec<Vec3>,
    joints: Vec<u8>,
    indices: Vec<u16>,
}

impl BodyMesh {
    /// An axis-aligned box in rest space, skinned to `bone`.
    fn add_box(&mut self, min: Vec3, max: Vec3, bone: Bone, color: Vec3) {
        let faces = [
            (Vec3::X, Vec3::Y, Vec3::Z),
            (Vec3::NEG_X, Vec3::Z, Vec3::Y),
            (Vec3::Y, Vec3::Z, Vec3::X),
            (Vec3::NEG_Y, Vec3::X, Vec3::Z),
            (Vec3::Z, Vec3::X, Vec3::Y),
            (Vec3::NEG_Z, Vec3::Y, Vec3::X),
        ];
        let center = 0.5 * (min + max);
        let half = 0.5 * (max - min);
        for (normal, u, v) in faces {
            let base = self.positions.len() as u16;
            for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let corner = normal + u * su + v * sv;
                self.positions.push(center + corner * half);
                self.normals.push(normal);
                self.colors.push(color);
                self.joints.push(bone.index() as u8);
            }
            // Counter-clockwise seen from outside.
            let (a, b, c, d) = (base, base + 1, base + 2, base + 3);
            if u.cross(v).dot(normal) > 0.0 {
                self.indices.extend([a, b, c, a, c, d]);
            } else {
                self.indices.extend([a, c, b, a, d, c]);
            }
        }
    }

    /// A box around the segment from `a` to `b` (axis aligned: every bone
    /// of the rest pose is), `thickness` across.
    fn add_segment(&mut self, a: Vec3, b: Vec3, thickness: Vec3, bone: Bone, color: Vec3) {
        let min = a.min(b) - thickness * 0.5;
        let max = a.max(b) + thickness * 0.5;
        self.add_box(min, max, bone, color);
    }
}

fn body_mesh(spec: &MannequinSpec, world: &[Vec3]) -> BodyMesh {
    use Bone::*;
    let at = |bone: Bone| world[bone.index()];
    let torso = Vec3::new(0.76, 0.66, 0.6);
    let limb = Vec3::new(0.85, 0.55, 0.4);
    let leg = Vec3::new(0.3, 0.38, 0.6);
    let dark = Vec3::new(0.2, 0.2, 0.24);
    let mut mesh = BodyMesh::default();
    let hips = at(Hips);
    mesh.add_box(
        hips + Vec3::new(-spec.hip_half_width - 0.05, -spec.pelvis_drop - 0.04, -0.09),
        hips + Vec3::new(spec.hip_half_width + 0.05, 0.06, 0.09),
        Hips,
        leg,
    );
    mesh.add_segment(
        at(Spine),
        at(Chest),
        Vec3::new(0.26, 0.0, 0.16),
        Spine,
        torso,
    );
    mesh.add_box(
        at(Chest) + Vec3::new(-spec.shoulder_half_width + 0.02, 0.0, -0.1),
        at(Chest) + Vec3::new(spec.shoulder_half_width - 0.02, spec.chest, 0.1),
        Chest,
        torso,
    );
    mesh.add_segment(at(Neck), at(Head), Vec3::new(0.08, 0.0, 0.08), Neck, limb);
    mesh.add_box(
        at(Head) + Vec3::new(-0.09, 0.0, -0.1),
        at(Head) + Vec3::new(0.09, 0.22, 0.11),
        Head,
        limb,
    );
    for left in [true, false] {
        let [upper, lower, foot, toe] = MannequinSpec::leg(left);
        mesh.add_segment(at(upper), at(lower), Vec3::splat(0.12), upper, leg);
        mesh.add_segment(at(lower), at(foot), Vec3::splat(0.1), lower, leg);
        // The foot's sole is at the floor: the ankle is `ankle_height` above it.
        let ankle = at(foot);
        mesh.add_box(
            Vec3::new(ankle.x - 0.05, 0.0, ankle.z - 0.06),
            Vec3::new(ankle.x + 0.05, spec.ankle_height + 0.02, at(toe).z),
            foot,
            dark,
        );
        mesh.add_box(
            Vec3::new(ankle.x - 0.045, 0.0, at(toe).z),
            Vec3::new(ankle.x + 0.045, spec.ankle_height * 0.45, at(toe).z + 0.06),
            toe,
            dark,
        );
        let (shoulder, upper_arm, forearm, hand) = if left {
            (ShoulderL, UpperArmL, LowerArmL, HandL)
        } else {
            (ShoulderR, UpperArmR, LowerArmR, HandR)
        };
        mesh.add_segment(
            at(shoulder),
            at(upper_arm),
            Vec3::splat(0.08),
            shoulder,
            torso,
        );
        mesh.add_segment(
            at(upper_arm),
            at(forearm),
            Vec3::splat(0.08),
            upper_arm,
            limb,
        );
        mesh.add_segment(at(forearm), at(hand), Vec3::splat(0.07), forearm, limb);
        mesh.add_segment(
            at(hand),
            at(hand) - Vec3::Y * 0.09,
            Vec3::new(0.03, 0.0, 0.08),
            hand,
            limb,
        );
    }
    mesh
}

/// The binary buffer with its views and accessors as JSON fragments.
#[derive(Default)]
struct GltfBuilder {
    bin: Vec<u8>,
    views: Vec<String>,
    accessors: Vec<String>,
}

const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_SHORT: u32 = 5123;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

impl GltfBuilder {
    /// Appends `bytes` as a buffer view (4-byte aligned); returns its index.
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        let target = target
            .map(|t| format!(r#","target":{t}"#))
            .unwrap_or_default();
        self.views.push(format!(
            r#"{{"buffer":0,"byteOffset":{offset},"byteLength":{}{target}}}"#,
            bytes.len()
        ));
        self.views.len() - 1
    }

    fn accessor(
        &mut self,
        view: usize,
        component: u32,
        count: usize,
        kind: &str,
        extra: &str,
    ) -> usize {
        self.accessors.push(format!(
            r#"{{"bufferView":{view},"componentType":{component},"count":{count},"type":"{kind}"{extra}}}"#
        ));
        self.accessors.len() - 1
    }

    fn floats(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
        values.into_iter().flat_map(f32::to_le_bytes).collect()
    }

    fn accessor_vec3(&mut self, values: &[Vec3], bounds: bool) -> usize {
        let bytes = Self::floats(values.iter().flat_map(|v| v.to_array()));
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        let extra = if bounds {
            let min = values.iter().fold(Vec3::INFINITY, |a, b| a.min(*b));
            let max = values.iter().fold(Vec3::NEG_INFINITY, |a, b| a.max(*b));
            format!(
                r#","min":[{},{},{}],"max":[{},{},{}]"#,
                min.x, min.y, min.z, max.x, max.y, max.z
            )
        } else {
            String::new()
        };
        self.accessor(view, FLOAT, values.len(), "VEC3", &extra)
    }

    fn accessor_vec4(&mut self, values: &[[f32; 4]]) -> usize {
        let bytes = Self::floats(values.iter().flatten().copied());
        let view = self.view(&bytes, None);
        self.accessor(view, FLOAT, values.len(), "VEC4", "")
    }

    fn accessor_times(&mut self, times: &[f32]) -> usize {
        let bytes = Self::floats(times.iter().copied());
        let view = self.view(&bytes, None);
        let min = times.first().copied().unwrap_or(0.0);
        let max = times.last().copied().unwrap_or(0.0);
        self.accessor(
            view,
            FLOAT,
            times.len(),
            "SCALAR",
            &format!(r#","min":[{min}],"max":[{max}]"#),
        )
    }

    fn accessor_joints(&mut self, joints: &[u8]) -> usize {
        let bytes: Vec<u8> = joints.iter().flat_map(|j| [*j, 0, 0, 0]).collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        self.accessor(view, UNSIGNED_BYTE, joints.len(), "VEC4", "")
    }

    /// Every vertex fully on its one joint.
    fn accessor_weights(&mut self, count: usize) -> usize {
        let bytes = Self::floats((0..count).flat_map(|_| [1.0, 0.0, 0.0, 0.0]));
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        self.accessor(view, FLOAT, count, "VEC4", "")
    }

    fn accessor_indices(&mut self, indices: &[u16]) -> usize {
        let bytes: Vec<u8> = indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessor(view, UNSIGNED_SHORT, indices.len(), "SCALAR", "")
    }

    fn accessor_mat4(&mut self, matrices: &[Mat4]) -> usize {
        let bytes = Self::floats(matrices.iter().flat_map(|m| m.to_cols_array()));
        let view = self.view(&bytes, None);
        self.accessor(view, FLOAT, matrices.len(), "MAT4", "")
    }
}

/// `"text"` with JSON escapes.
fn json_string(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The GLB container: a 12-byte header, the JSON chunk (padded with
/// spaces) and the BIN chunk (padded with zeros).
fn glb_container(mut json: Vec<u8>, mut bin: Vec<u8>) -> Vec<u8> {
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}
