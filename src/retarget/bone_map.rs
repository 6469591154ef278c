//! Which bone of a skeleton is which humanoid bone: an explicit map, or a
//! normalised name matcher that knows the common naming schemes.

use bevy::reflect::Reflect;

use super::humanoid::HumanoidBone;
use super::transfer::is_above;

/// The side of a limb bone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Left,
    Right,
    Centre,
}

/// `mixamorig:LeftUpLeg` -> `["mixamorig", "left", "up", "leg"]`;
/// `spine_01` -> `["spine", "1"]`.
fn tokens(name: &str) -> Vec<String> {
    let mut tokens = Vec::new();
    let mut current = String::new();
    let mut previous: Option<char> = None;
    for c in name.chars() {
        let boundary = !c.is_alphanumeric()
            || previous.is_some_and(|p| {
                (p.is_lowercase() && c.is_uppercase())
                    || (p.is_alphabetic() && c.is_ascii_digit())
                    || (p.is_ascii_digit() && c.is_alphabetic())
            });
        if boundary && !current.is_empty() {
            tokens.push(std::mem::take(&mut current));
        }
        if c.is_alphanumeric() {
            current.extend(c.to_lowercase());
        }
        previous = Some(c);
    }
    if !current.is_empty() {
        tokens.push(current);
    }
    // Numbers without their leading zeros: `01` and `1` are the same.
    tokens
        .into_iter()
        .map(|t| {
            if t.chars().all(|c| c.is_ascii_digit()) {
                t.trim_start_matches('0').to_string()
            } else {
                t
            }
        })
        .filter(|t| !t.is_empty())
        .collect()
}

/// Prefixes and filler words rigs put on bone names.
const FILLER: &[&str] = &[
    "mixamorig",
    "def",
    "org",
    "mch",
    "b",
    "bip",
    "bone",
    "jnt",
    "j",
    "base",
];

/// The side and the normalised core of a bone name:
/// `mixamorig:LeftUpLeg` -> `(Left, "upleg")`, `thigh_l` -> `(Left, "thigh")`.
fn normalise(name: &str) -> (Side, String) {
    let mut side = Side::Centre;
    let mut core = String::new();
    let mut previous = String::new();
    for token in tokens(name) {
        match token.as_str() {
            "left" | "l" => side = Side::Left,
            "right" | "r" => side = Side::Right,
            // VRM's centre bones: `J_Bip_C_Hips`.
            "c" => side = Side::Centre,
            // Mixamo's numbered prefix: `mixamorig1:Hips`.
            t if previous == "mixamorig" && t.chars().all(|c| c.is_ascii_digit()) => {}
            t if FILLER.contains(&t) => {}
            t => core.push_str(t),
        }
        previous = token;
    }
    (side, core)
}

impl HumanoidBone {
    /// Normalised names this bone goes by, best first (each inner list is
    /// one priority tier).
    fn aliases(self) -> &'static [&'static [&'static str]] {
        use HumanoidBone::*;
        match self {
            Hips => &[&["hips", "pelvis"], &["hip"]],
            // Blender/Quaternius rigs: Hips > Abdomen > Torso > Chest.
            Spine => &[
                &["spine"],
                &["spine1", "spinelower"],
                &["abdomen"],
                &["torso"],
            ],
            Chest => &[&["chest", "upperchest", "spine2"], &["spine3"]],
            Neck => &[&["neck"], &["neck1"]],
            Head => &[&["head"]],
            UpperLegL | UpperLegR => &[&["upleg", "upperleg", "thigh", "legupper"]],
            LowerLegL | LowerLegR => &[&["leg", "lowerleg", "calf", "shin", "leglower"], &["knee"]],
            FootL | FootR => &[&["foot"], &["ankle"]],
            ToeL | ToeR => &[&["toe", "toes", "ball"]],
            ShoulderL | ShoulderR => &[&["shoulder", "clavicle"]],
            UpperArmL | UpperArmR => &[&["arm", "upperarm", "armupper"]],
            LowerArmL | LowerArmR => &[&["forearm", "lowerarm", "armlower"], &["elbow"]],
            HandL | HandR => &[&["hand"], &["wrist"], &["palm"], &["fist"]],
        }
    }

    fn side(self) -> Side {
        use HumanoidBone::*;
        match self {
            Hips | Spine | Chest | Neck | Head => Side::Centre,
            UpperLegL | LowerLegL | FootL | ToeL | ShoulderL | UpperArmL | LowerArmL | HandL => {
                Side::Left
            }
            _ => Side::Right,
        }
    }

    /// Bones a humanoid rig may lack (KayKit has no shoulders).
    pub fn optional(self) -> bool {
        use HumanoidBone::*;
        matches!(self, ShoulderL | ShoulderR | ToeL | ToeR | Neck)
    }
}

/// One skeleton's bones matched to humanoid bones.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct HumanoidMap {
    /// For each humanoid bone (indexed like `Bone::ALL`), the name of the
    /// skeleton's bone, if found.
    pub bones: Vec<Option<String>>,
    /// Humanoid bones that more than one bone name matched equally well,
    /// with the candidates: nothing is guessed for them.
    pub ambiguous: Vec<(String, Vec<String>)>,
    /// Bone names that matched no humanoid bone (fingers, twist bones,
    /// props).
    pub unmatched: Vec<String>,
}

/// What went wrong building a map.
#[derive(Clone, Debug, PartialEq)]
pub enum BoneMapError {
    /// Required humanoid bones were not found (names listed).
    Missing(Vec<String>),
    /// Humanoid bones matched by several names.
    Ambiguous(Vec<(String, Vec<String>)>),
    /// An explicit map names bones the skeleton does not have.
    UnknownBones(Vec<String>),
    /// An explicit map names bones the skeleton has more than one of (a
    /// prop or socket named like a bone, with no skin to tell the bone by):
    /// which is meant cannot be told.
    NameOnSeveralBones(Vec<String>),
    /// One bone is named for several humanoid bones (bone name, then the
    /// humanoid bones): it can follow only one of them.
    NamedTwice(Vec<(String, Vec<String>)>),
}

impl core::fmt::Display for BoneMapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Missing(bones) => write!(f, "no bone found for {}", bones.join(", ")),
            Self::Ambiguous(list) => {
                write!(f, "ambiguous bones: ")?;
                for (bone, names) in list {
                    write!(f, "{bone} could be any of {}; ", names.join(", "))?;
                }
                write!(f, "name them in an explicit map")
            }
            Self::UnknownBones(names) => {
                write!(f, "the skeleton has no bones named {}", names.join(", "))
            }
            Self::NameOnSeveralBones(names) => write!(
                f,
                "the skeleton has more than one node named {}: rename the ones that are not bones",
                names.join(", ")
            ),
            Self::NamedTwice(list) => {
                write!(f, "bones named for more than one humanoid bone: ")?;
                for (name, bones) in list {
                    write!(f, "{name} for {}; ", bones.join(" and "))?;
                }
                write!(f, "give each humanoid bone a bone of its own")
            }
        }
    }
}

impl std::error::Error for BoneMapError {}

impl HumanoidMap {
    /// Matches `names` (a skeleton's bone names) to the humanoid bones by
    /// their normalised names: Mixamo (`mixamorig:LeftUpLeg`), Rigify
    /// (`thigh.L`), Unreal (`thigh_l`, `calf_l`), KayKit (`upperleg.l`),
    /// GDQuest (`thigh.l`, `calf.l`), `pelvis` or `hips`, and so on.
    ///
    /// ```
    /// # use bevy_ik_rig::retarget::HumanoidMap;
    /// # use bevy_ik_rig::retarget::HumanoidBone as Bone;
    /// let map = HumanoidMap::match_names(["mixamorig:Hips", "mixamorig:LeftUpLeg", "mixamorig:LeftLeg"]);
    /// assert_eq!(map.name(Bone::LowerLegL), Some("mixamorig:LeftLeg"));
    /// ```
    pub fn match_names<'a>(names: impl IntoIterator<Item = &'a str>) -> Self {
        let names: Vec<(&str, Side, String)> = names
            .into_iter()
            .map(|name| {
                let (side, core) = normalise(name);
                (name, side, core)
            })
            .collect();
        let mut map = Self {
            bones: vec![None; HumanoidBone::ALL.len()],
            ..Default::default()
        };
        let mut used = vec![false; names.len()];
        for bone in HumanoidBone::ALL {
            for tier in bone.aliases() {
                let found: Vec<usize> = names
                    .iter()
                    .enumerate()
                    .filter(|(_, (_, side, core))| {
                        *side == bone.side() && tier.contains(&core.as_str())
                    })
                    .map(|(index, _)| index)
                    .collect();
                match found.as_slice() {
                    [] => continue,
                    [one] => {
                        map.bones[bone.index()] = Some(names[*one].0.to_string());
                        used[*one] = true;
                    }
                    many => map.ambiguous.push((
                        format!("{bone:?}"),
                        many.iter().map(|i| names[*i].0.to_string()).collect(),
                    )),
                }
                break;
            }
        }
        map.unmatched = names
            .iter()
            .zip(&used)
            .filter(|(_, used)| !**used)
            .map(|((name, _, _), _)| name.to_string())
            .collect();
        map
    }

    /// [`match_names`](Self::match_names) on a skeleton's bones, then put
    /// right by its hierarchy (`parents[i]`: the index in `names` of bone
    /// `i`'s parent): a hips bone the legs do not hang from gives way to its
    /// parent that they do (Blender and Quaternius rigs hang the legs from
    /// `Body`, the parent of `Hips`), and a foot that is not below the lower
    /// leg (an IK control bone) gives way to the lower leg's only child
    /// (`LowerLeg.L_end`).
    ///
    /// ```
    /// # use bevy_ik_rig::retarget::HumanoidMap;
    /// # use bevy_ik_rig::retarget::HumanoidBone as Bone;
    /// let names = ["Body", "Hips", "UpperLeg.L", "LowerLeg.L", "LowerLeg.L_end", "Foot.L"];
    /// let parents = [None, Some(0), Some(0), Some(2), Some(3), None];
    /// let map = HumanoidMap::match_skeleton(&names, &parents);
    /// assert_eq!(map.name(Bone::Hips), Some("Body"));
    /// assert_eq!(map.name(Bone::FootL), Some("LowerLeg.L_end"));
    /// ```
    pub fn match_skeleton(names: &[&str], parents: &[Option<usize>]) -> Self {
        use HumanoidBone::*;
        let mut map = Self::match_names(names.iter().copied());
        let index = |map: &Self, bone: HumanoidBone| {
            map.name(bone)
                .and_then(|name| names.iter().position(|n| *n == name))
        };
        // `ancestor` is above `bone` in the hierarchy.
        let above = |ancestor: usize, bone: usize| is_above(parents, ancestor, bone);
        let mut changed = false;
        if let (Some(hips), Some(thigh)) = (index(&map, Hips), index(&map, UpperLegL))
            && !above(hips, thigh)
            && let Some(parent) = parents.get(hips).copied().flatten()
            && above(parent, thigh)
        {
            map.bones[Hips.index()] = Some(names[parent].to_string());
            changed = true;
        }
        for (lower, foot) in [(LowerLegL, FootL), (LowerLegR, FootR)] {
            let Some(lower_index) = index(&map, lower) else {
                continue;
            };
            // A foot below the lower leg (its child, or under a twist or
            // roll segment) is the foot.
            if index(&map, foot).is_some_and(|f| above(lower_index, f)) {
                continue;
            }
            let children: Vec<usize> = (0..names.len())
                .filter(|&child| parents.get(child) == Some(&Some(lower_index)))
                .collect();
            // (Not a bone mapped already: a toe under a footless shin.)
            let mapped = |child: usize| map.bones.iter().flatten().any(|bone| bone == names[child]);
            if let [only] = children[..]
                && !mapped(only)
            {
                map.bones[foot.index()] = Some(names[only].to_string());
                changed = true;
            }
        }
        if changed {
            map.unmatched = names
                .iter()
                .filter(|name| !map.bones.iter().flatten().any(|bone| bone == *name))
                .map(|name| name.to_string())
                .collect();
        }
        map
    }

    /// An explicit map: `(humanoid bone, bone name)` pairs, checked against
    /// the skeleton's `names`.
    pub fn explicit<'a>(
        pairs: impl IntoIterator<Item = (HumanoidBone, &'a str)>,
        names: &[&str],
    ) -> Result<Self, BoneMapError> {
        let mut map = Self {
            bones: vec![None; HumanoidBone::ALL.len()],
            ..Default::default()
        };
        let mut unknown = Vec::new();
        for (bone, name) in pairs {
            if names.contains(&name) {
                map.bones[bone.index()] = Some(name.to_string());
            } else {
                unknown.push(name.to_string());
            }
        }
        if !unknown.is_empty() {
            return Err(BoneMapError::UnknownBones(unknown));
        }
        map.unmatched = names
            .iter()
            .filter(|name| !map.bones.iter().flatten().any(|b| b == *name))
            .map(|name| name.to_string())
            .collect();
        Ok(map)
    }

    /// The bone name for `bone`, if mapped.
    pub fn name(&self, bone: HumanoidBone) -> Option<&str> {
        // (A map built by hand may list fewer bones: the rest are unmapped.)
        self.bones.get(bone.index())?.as_deref()
    }

    /// Humanoid bones with no bone, the optional ones left out.
    pub fn missing(&self) -> Vec<HumanoidBone> {
        HumanoidBone::ALL
            .into_iter()
            .filter(|bone| !bone.optional() && self.name(*bone).is_none())
            .collect()
    }

    /// `Ok` when every required humanoid bone is mapped, none is
    /// ambiguous and no bone is named for two.
    pub fn check(&self) -> Result<(), BoneMapError> {
        if !self.ambiguous.is_empty() {
            return Err(BoneMapError::Ambiguous(self.ambiguous.clone()));
        }
        let mut twice: Vec<(String, Vec<String>)> = Vec::new();
        for (index, name) in self.bones.iter().enumerate() {
            let Some(name) = name else { continue };
            let first = self
                .bones
                .iter()
                .position(|other| other.as_ref() == Some(name));
            if first != Some(index) {
                continue;
            }
            let bones: Vec<String> = HumanoidBone::ALL
                .iter()
                .filter(|bone| self.name(**bone) == Some(name.as_str()))
                .map(|bone| format!("{bone:?}"))
                .collect();
            if bones.len() > 1 {
                twice.push((name.clone(), bones));
            }
        }
        if !twice.is_empty() {
            return Err(BoneMapError::NamedTwice(twice));
        }
        let missing = self.missing();
        if !missing.is_empty() {
            return Err(BoneMapError::Missing(
                missing.iter().map(|bone| format!("{bone:?}")).collect(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use HumanoidBone as Bone;

    /// A foot under a twist segment of the shin is below the lower leg:
    /// it stays the foot (the twist bone, the shin's only child, is not
    /// taken for it).
    #[test]
    fn a_foot_below_a_shin_twist_bone_stays_the_foot() {
        let names = ["Hips", "UpperLeg.L", "LowerLeg.L", "Twist.L", "Foot.L"];
        let parents = [None, Some(0), Some(1), Some(2), Some(3)];
        let map = HumanoidMap::match_skeleton(&names, &parents);
        assert_eq!(map.name(Bone::LowerLegL), Some("LowerLeg.L"));
        assert_eq!(map.name(Bone::FootL), Some("Foot.L"));
    }

    /// A shin with no foot whose only child is its toe: the toe is not
    /// taken for the foot as well (it was both `FootL` and `ToeL`).
    #[test]
    fn a_toe_under_a_footless_shin_is_not_the_foot_too() {
        let names = ["Hips", "UpperLeg.L", "LowerLeg.L", "Toe.L"];
        let parents = [None, Some(0), Some(1), Some(2)];
        let map = HumanoidMap::match_skeleton(&names, &parents);
        assert_eq!(map.name(Bone::ToeL), Some("Toe.L"));
        assert_eq!(map.name(Bone::FootL), None);
    }

    /// Mixamo's numbered prefix (`mixamorig1:`, as Blender exports a second
    /// import) and VRM's centre bones (`J_Bip_C_Hips`): matched as their
    /// plain names are. Before, the number and the `C` were taken into the
    /// name (`1hips`, `chips`): no bone looked like the hips.
    #[test]
    fn mixamo_numbered_and_vrm_centre_names_are_matched() {
        for names in [
            [
                "mixamorig1:Hips",
                "mixamorig1:Spine",
                "mixamorig1:LeftUpLeg",
            ],
            ["J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_L_UpperLeg"],
        ] {
            let map = HumanoidMap::match_names(names);
            assert_eq!(map.name(Bone::Hips), Some(names[0]), "{names:?}");
            assert_eq!(map.name(Bone::Spine), Some(names[1]), "{names:?}");
            assert_eq!(map.name(Bone::UpperLegL), Some(names[2]), "{names:?}");
        }
    }

    /// One bone named for two humanoid bones (an upper arm for the forearm
    /// too): refused, naming both. (It was taken, the later one winning:
    /// the arm went rigid, `problem()` None.)
    #[test]
    fn a_bone_named_for_two_humanoid_bones_is_refused() {
        let names = ["upperarm.l", "lowerarm.l"];
        let map = HumanoidMap::explicit(
            [
                (Bone::UpperArmL, "upperarm.l"),
                (Bone::LowerArmL, "upperarm.l"),
            ],
            &names,
        )
        .unwrap();
        let error = map.check().unwrap_err();
        assert_eq!(
            error,
            BoneMapError::NamedTwice(vec![(
                "upperarm.l".to_string(),
                vec!["UpperArmL".to_string(), "LowerArmL".to_string()]
            )])
        );
        assert!(
            error
                .to_string()
                .contains("upperarm.l for UpperArmL and LowerArmL"),
            "{error}"
        );
    }
}
