//! Which drone a pose belongs to: body names discovered from the recording.
//!
//! The rule, in order (the first that applies wins):
//!
//! 1. **Explicit mapping** ([`crate::ReaderOptions::bodies`]): its keys are looked up as the
//!    schema's per-pose name (or `<topic>#<index>`, see 2), then the topic, then the name the
//!    rules 2–5 would give, then the frame id; a hit gives the mapped drone name.
//! 2. **The schema's per-pose name**: `NamedPose.name`, a transform's `child_frame_id`,
//!    Odometry's `child_frame_id`; for `foxglove.PosesInFrame`, whose poses have no names,
//!    `<topic>#<index>` (e.g. `/formation/poses#2`).
//! 3. **The topic's namespace**: its first segment when the topic has two or more
//!    (`/uav1/pose` → `uav1`, `/cf2/mocap/pose` → `cf2`).
//! 4. **The frame id**, unless it names a world frame ([`is_world_frame`]).
//! 5. **The topic** itself, without its leading `/` (`/pose` → `pose`).

use std::collections::BTreeMap;

/// Frame ids that name a fixed world frame rather than a body (compared without a leading `/`).
pub const WORLD_FRAMES: [&str; 5] = ["world", "map", "odom", "earth", "mocap"];

/// Whether `frame_id` names a world frame: empty, or one of [`WORLD_FRAMES`].
pub fn is_world_frame(frame_id: &str) -> bool {
    let frame = frame_id.trim_start_matches('/');
    frame.is_empty() || WORLD_FRAMES.contains(&frame)
}

/// What is known of a pose when its body is named.
#[derive(Debug, Clone, Copy)]
pub struct PoseOrigin<'a> {
    /// The channel's topic.
    pub topic: &'a str,
    /// The schema's per-pose name, if any.
    pub pose_name: Option<&'a str>,
    /// Index within a message of unnamed poses, if any.
    pub array_index: Option<usize>,
    /// The pose's frame id.
    pub frame_id: &'a str,
}

/// Names the body of a pose by the [module's rule](self).
pub fn body_name(mapping: Option<&BTreeMap<String, String>>, origin: PoseOrigin<'_>) -> String {
    let indexed = origin
        .array_index
        .filter(|_| origin.pose_name.is_none())
        .map(|i| format!("{}#{i}", origin.topic));
    let per_pose = origin
        .pose_name
        .filter(|n| !n.is_empty())
        .map(str::to_owned)
        .or(indexed);
    let automatic = per_pose
        .clone()
        .or_else(|| topic_namespace(origin.topic).map(str::to_owned))
        .or_else(|| (!is_world_frame(origin.frame_id)).then(|| origin.frame_id.to_owned()))
        .unwrap_or_else(|| origin.topic.trim_start_matches('/').to_owned());

    if let Some(mapping) = mapping {
        let keys = [
            per_pose.as_deref(),
            Some(origin.topic),
            Some(automatic.as_str()),
            Some(origin.frame_id),
        ];
        if let Some(drone) = keys.into_iter().flatten().find_map(|k| mapping.get(k)) {
            return drone.clone();
        }
    }
    automatic
}

/// The first segment of a topic with at least two segments: `/uav1/pose` → `uav1`.
pub fn topic_namespace(topic: &str) -> Option<&str> {
    let mut segments = topic.split('/').filter(|s| !s.is_empty());
    let first = segments.next()?;
    segments.next().map(|_| first)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn origin<'a>(
        topic: &'a str,
        pose_name: Option<&'a str>,
        array_index: Option<usize>,
        frame_id: &'a str,
    ) -> PoseOrigin<'a> {
        PoseOrigin {
            topic,
            pose_name,
            array_index,
            frame_id,
        }
    }

    #[test]
    fn automatic_rule_in_order() {
        // 2: per-pose name beats the topic.
        assert_eq!(
            body_name(None, origin("/poses", Some("cf231"), None, "world")),
            "cf231"
        );
        assert_eq!(
            body_name(None, origin("/formation/poses", None, Some(2), "world")),
            "/formation/poses#2"
        );
        // 3: topic namespace.
        assert_eq!(
            body_name(None, origin("/uav1/pose", None, None, "world")),
            "uav1"
        );
        assert_eq!(
            body_name(None, origin("cf2/mocap/pose", None, None, "x")),
            "cf2"
        );
        // 4: frame id when the topic has one segment and the frame is not a world frame.
        assert_eq!(
            body_name(None, origin("/pose", None, None, "RigidBody3")),
            "RigidBody3"
        );
        // 5: the topic.
        assert_eq!(
            body_name(None, origin("/pose", None, None, "/world")),
            "pose"
        );
        assert_eq!(body_name(None, origin("/pose", Some(""), None, "")), "pose");
    }

    #[test]
    fn mapping_wins_and_is_looked_up_by_name_topic_auto_then_frame() {
        let mapping: BTreeMap<String, String> = [
            ("cf231", "leader"),
            ("/uav2/pose", "second"),
            ("uav3", "third"),
            ("RigidBody4", "fourth"),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect();
        let m = Some(&mapping);
        assert_eq!(
            body_name(m, origin("/poses", Some("cf231"), None, "world")),
            "leader"
        );
        assert_eq!(
            body_name(m, origin("/uav2/pose", None, None, "world")),
            "second"
        );
        assert_eq!(
            body_name(m, origin("/uav3/pose", None, None, "world")),
            "third"
        );
        assert_eq!(
            body_name(m, origin("/uav9/pose", None, None, "RigidBody4")),
            "fourth"
        );
        // No key matches: the automatic name.
        assert_eq!(
            body_name(m, origin("/uav9/pose", None, None, "world")),
            "uav9"
        );
    }

    #[test]
    fn world_frames() {
        for frame in ["world", "/world", "map", "odom", "", "mocap"] {
            assert!(is_world_frame(frame), "{frame}");
        }
        for frame in ["cf1", "base_link", "worlds"] {
            assert!(!is_world_frame(frame), "{frame}");
        }
    }
}
