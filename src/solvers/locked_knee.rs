//! A two-bone chain whose middle joint (a knee, an elbow) stands a little
//! behind its root-end line, against the way it should bend (an
//! over-straightened, locked knee; float noise on a straight rest pose):
//! bent the way a straight chain is, not kept bent backward (which a pole
//! would have turned half a turn about the line, the thigh twisted round).
//! Foot planting's legs and `TwoBoneIk` chains with a pole use it.

use bevy::math::Vec3;

use super::pose::{JointPose, rotate_joint};
use super::shortest_arc;

/// How bent a leg must be (its knee's distance from the hip-ankle line,
/// as a share of the leg's length) for its own bend plane to be kept
/// whole: below it, the character's forward is mixed in, all of it for a
/// straight leg, which has no plane of its own.
pub(crate) const STRAIGHT_LEG: f32 = 0.02;

/// How far a leg's knee stands off its hip-ankle line, and toward where
/// (`knee - (hip + ankle) / 2` across the line: it also runs along the
/// line when the thigh and shin differ in length); the leg's length; the
/// line's direction (zero when the ankle is on the hip).
pub(crate) fn knee_off_line(leg: &[JointPose; 3]) -> (Vec3, f32, Vec3) {
    let [hip, knee, ankle] = leg.map(|joint| joint.position);
    let bend = knee - 0.5 * (hip + ankle);
    let length = hip.distance(knee) + knee.distance(ankle);
    let axis = (ankle - hip).normalize_or_zero();
    (bend - axis * bend.dot(axis), length, axis)
}

/// Whether a leg's knee, behind its hip-ankle line (against `forward`),
/// is kept bent backward: from [`STRAIGHT_LEG`] of the leg's length behind
/// on, and, once it was (`was_back`, last frame's answer), until it comes
/// within half of that. Nearer the line it is a locked, over-straightened
/// knee, which [`straighten_locked_knee`] bends forward. The band between
/// keeps a knee about that far behind from changing sides frame after
/// frame. The leg is measured by its [`knee_off_line`].
pub(crate) fn knee_kept_back(
    (off_line, length, _): (Vec3, f32, Vec3),
    forward: Vec3,
    was_back: bool,
) -> bool {
    let band = STRAIGHT_LEG * length;
    let off = off_line.length();
    off_line.dot(forward) < 0.0 && (off >= band || (was_back && off >= 0.5 * band))
}

/// Straightens a leg whose knee stands behind its hip-ankle line (against
/// `forward`) and is not `kept_back` ([`knee_kept_back`]: a locked,
/// over-straightened knee), turning the shin onto the thigh's line, so
/// that it bends toward forward as a straight leg does. Kept bent
/// backward, the leg's pole (forward) would have it turned half a turn
/// about the line to put the knee there, the thigh and shin twisted round
/// (or, from half of the zone on, the knee left bent backward): the pose
/// changing sides as the knee crosses that point.
pub(crate) fn straighten_locked_knee(leg: &mut [JointPose; 3], forward: Vec3, kept_back: bool) {
    let (off_line, _, _) = knee_off_line(leg);
    if !kept_back && off_line.dot(forward) < 0.0 {
        straighten_knee(leg);
    }
}

/// Turns a leg's shin onto its thigh's line.
pub(crate) fn straighten_knee(leg: &mut [JointPose; 3]) {
    straighten_at(leg, 1);
}

/// Turns the bone below `joint` of a chain (root first) onto the line of
/// the bone above it.
fn straighten_at(chain: &mut [JointPose], joint: usize) {
    let [before, at, after] = [joint - 1, joint, joint + 1].map(|index| chain[index].position);
    if let (Some(into), Some(out)) = ((at - before).try_normalize(), (after - at).try_normalize()) {
        rotate_joint(chain, joint, shortest_arc(out, into));
    }
}

/// How far a leg of three segments may bend at each inner joint and still
/// be taken for straight by [`straighten_nearly_straight_leg`] (radians):
/// a rest pose's rounding, far below a rigger's pre-bend.
const ROUNDING_BEND: f32 = 2e-3;

/// Straightens a leg of three segments (hip, knee, hock, ankle) that is
/// straight but for a rounding (each inner joint bent at most
/// [`ROUNDING_BEND`]) with both inner joints behind its hip-ankle line,
/// against `forward`: turning the shin onto the thigh's line and the
/// foot's bone onto the shin's, so that it bends toward forward as a
/// straight leg does. Kept, a rounding's bend backward (2e-4 rad) would be
/// scaled up by the bend-ratio solve into a knee folded backward. (A leg
/// bent by more, or zigzag as a dog's hind leg is, keeps its shape: the
/// animation's.)
pub(crate) fn straighten_nearly_straight_leg(leg: &mut [JointPose; 4], forward: Vec3) {
    let [hip, knee, hock, ankle] = leg.map(|joint| joint.position);
    let (Some(axis), Some(thigh), Some(shin), Some(foot)) = (
        (ankle - hip).try_normalize(),
        (knee - hip).try_normalize(),
        (hock - knee).try_normalize(),
        (ankle - hock).try_normalize(),
    ) else {
        return;
    };
    let off_line = |joint: Vec3| {
        let from_hip = joint - hip;
        (from_hip - axis * from_hip.dot(axis)).dot(forward)
    };
    let least_cos = ROUNDING_BEND.cos();
    let rounding = thigh.dot(shin) >= least_cos && shin.dot(foot) >= least_cos;
    let (knee_off, hock_off) = (off_line(knee), off_line(hock));
    if rounding && knee_off <= 0.0 && hock_off <= 0.0 && knee_off + hock_off < 0.0 {
        straighten_at(leg, 1);
        straighten_at(leg, 2);
    }
}
